//! CRC-32C (Castagnoli), the integrity check of every frame.
//!
//! Parameters (the "CRC-32/ISCSI" entry of the CRC catalogue):
//!
//! | width | poly (normal) | poly (reflected) | init | refin/refout | xorout | check (`"123456789"`) |
//! |---|---|---|---|---|---|---|
//! | 32 | `0x1EDC6F41` | `0x82F63B78` | `0xFFFFFFFF` | true/true | `0xFFFFFFFF` | `0xE3069283` |
//!
//! The 256-entry table (1 KiB) is computed at compile time; the AVR firmware may
//! use the same table in flash or the bit-wise loop of [`crc32c_bitwise`], which
//! gives identical results.

/// Reflected CRC-32C polynomial.
pub const POLY_REFLECTED: u32 = 0x82F6_3B78;

/// CRC of the ASCII string `"123456789"` (the catalogue's check value).
pub const CHECK: u32 = 0xE306_9283;

const fn make_table() -> [u32; 256] {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                (c >> 1) ^ POLY_REFLECTED
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}

/// The 256-entry lookup table, `TABLE[i]` = CRC register after shifting in byte `i`.
pub static TABLE: [u32; 256] = make_table();

/// CRC-32C of `data` (table-driven).
///
/// ```
/// assert_eq!(anat_protocol::crc::crc32c(b"123456789"), anat_protocol::crc::CHECK);
/// ```
pub fn crc32c(data: &[u8]) -> u32 {
    !crc32c_update(0xFFFF_FFFF, data)
}

/// Feeds `data` into a running (non-finalised) CRC register.
///
/// Start with `0xFFFF_FFFF` and finish with a bit-wise NOT; this is how a
/// receiver can compute the CRC byte by byte as bytes arrive.
///
/// ```
/// use anat_protocol::crc::{crc32c, crc32c_update};
/// let reg = crc32c_update(crc32c_update(0xFFFF_FFFF, b"1234"), b"56789");
/// assert_eq!(!reg, crc32c(b"123456789"));
/// ```
pub fn crc32c_update(mut reg: u32, data: &[u8]) -> u32 {
    for &b in data {
        // The index is `u8`-sized, so it is always in bounds of the 256-entry table.
        let idx = ((reg ^ u32::from(b)) & 0xFF) as u8;
        reg = (reg >> 8) ^ TABLE[usize::from(idx)];
    }
    reg
}

/// CRC-32C computed bit by bit, without a table: the reference for small
/// targets (what an AVR without room for the 1 KiB table runs).
///
/// ```
/// use anat_protocol::crc::{crc32c, crc32c_bitwise};
/// assert_eq!(crc32c_bitwise(b"anat"), crc32c(b"anat"));
/// ```
pub fn crc32c_bitwise(data: &[u8]) -> u32 {
    let mut reg: u32 = 0xFFFF_FFFF;
    for &b in data {
        reg ^= u32::from(b);
        for _ in 0..8 {
            let mask = (reg & 1).wrapping_neg();
            reg = (reg >> 1) ^ (POLY_REFLECTED & mask);
        }
    }
    !reg
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value() {
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c_bitwise(b"123456789"), 0xE306_9283);
    }

    #[test]
    fn empty_input() {
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn table_matches_bitwise() {
        let mut data = [0u8; 300];
        for (i, d) in data.iter_mut().enumerate() {
            *d = (i as u8).wrapping_mul(37).wrapping_add(11);
        }
        for n in 0..data.len() {
            assert_eq!(crc32c(&data[..n]), crc32c_bitwise(&data[..n]), "n = {n}");
        }
    }
}
