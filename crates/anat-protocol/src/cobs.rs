//! Consistent Overhead Byte Stuffing (Cheshire & Baker, 1999).
//!
//! COBS rewrites a frame so that it contains no `0x00`; a single `0x00` then
//! ends the frame on the wire, so a receiver resynchronises at the next zero
//! byte whatever garbage came before. For frames shorter than 254 bytes (all of
//! ours) the encoded frame is exactly one byte longer than the raw one.

/// Bytes of COBS output for `len` raw bytes (worst case, without the delimiter).
///
/// ```
/// assert_eq!(anat_protocol::cobs::max_encoded_len(25), 26);
/// assert_eq!(anat_protocol::cobs::max_encoded_len(0), 1);
/// ```
pub const fn max_encoded_len(len: usize) -> usize {
    len + len / 254 + 1
}

/// Errors of COBS encoding or decoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum CobsError {
    /// The output buffer is too small.
    BufferTooSmall {
        /// Bytes that would be needed.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// A `0x00` byte inside an encoded frame (it may only be the delimiter).
    ZeroByte {
        /// Position of the zero in the encoded input.
        at: usize,
    },
    /// A code byte announces more bytes than the frame holds.
    Truncated {
        /// Position of the offending code byte.
        at: usize,
        /// The code byte.
        code: u8,
        /// Length of the encoded input.
        len: usize,
    },
}

/// Encodes `raw` into `out` (no trailing delimiter) and returns the length written.
///
/// ```
/// let mut out = [0u8; 8];
/// let n = anat_protocol::cobs::encode(&[0x11, 0x00, 0x22], &mut out)?;
/// assert_eq!(&out[..n], &[0x02, 0x11, 0x02, 0x22]);
/// # Ok::<(), anat_protocol::cobs::CobsError>(())
/// ```
pub fn encode(raw: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let needed = max_encoded_len(raw.len());
    if out.len() < needed {
        return Err(CobsError::BufferTooSmall {
            needed,
            available: out.len(),
        });
    }
    let mut code_at = 0usize;
    let mut w = 1usize;
    let mut code: u8 = 1;
    for &b in raw {
        if b == 0 {
            out[code_at] = code;
            code_at = w;
            w += 1;
            code = 1;
        } else {
            out[w] = b;
            w += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                code_at = w;
                w += 1;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    Ok(w)
}

/// Decodes one COBS frame `enc` (without its delimiter) into `out`.
///
/// ```
/// let mut out = [0u8; 8];
/// let n = anat_protocol::cobs::decode(&[0x02, 0x11, 0x02, 0x22], &mut out)?;
/// assert_eq!(&out[..n], &[0x11, 0x00, 0x22]);
/// # Ok::<(), anat_protocol::cobs::CobsError>(())
/// ```
pub fn decode(enc: &[u8], out: &mut [u8]) -> Result<usize, CobsError> {
    let mut r = 0usize;
    let mut w = 0usize;
    while r < enc.len() {
        let code = enc[r];
        if code == 0 {
            return Err(CobsError::ZeroByte { at: r });
        }
        let end = r + usize::from(code);
        if end > enc.len() {
            return Err(CobsError::Truncated {
                at: r,
                code,
                len: enc.len(),
            });
        }
        for (i, &b) in enc[r + 1..end].iter().enumerate() {
            if b == 0 {
                return Err(CobsError::ZeroByte { at: r + 1 + i });
            }
            let slot = out.get_mut(w).ok_or(CobsError::BufferTooSmall {
                needed: w + 1,
                available: w,
            })?;
            *slot = b;
            w += 1;
        }
        r = end;
        if code != 0xFF && r < enc.len() {
            let slot = out.get_mut(w).ok_or(CobsError::BufferTooSmall {
                needed: w + 1,
                available: w,
            })?;
            *slot = 0;
            w += 1;
        }
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roundtrip(raw: &[u8]) {
        let mut enc = [0u8; 600];
        let n = encode(raw, &mut enc).unwrap();
        assert!(n <= max_encoded_len(raw.len()));
        assert!(!enc[..n].contains(&0));
        let mut dec = [0u8; 600];
        let m = decode(&enc[..n], &mut dec).unwrap();
        assert_eq!(&dec[..m], raw);
    }

    #[test]
    fn known_examples() {
        // Examples from the COBS paper / Wikipedia.
        let mut out = [0u8; 300];
        let n = encode(&[0x00], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x01, 0x01]);
        let n = encode(&[0x00, 0x00], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x01, 0x01, 0x01]);
        let n = encode(&[0x11, 0x22, 0x00, 0x33], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x03, 0x11, 0x22, 0x02, 0x33]);
        let n = encode(&[], &mut out).unwrap();
        assert_eq!(&out[..n], &[0x01]);
        let raw: [u8; 254] = core::array::from_fn(|i| (i + 1) as u8);
        let n = encode(&raw, &mut out).unwrap();
        assert_eq!(n, 256);
        assert_eq!(out[0], 0xFF);
        assert_eq!(out[255], 0x01);
    }

    #[test]
    fn roundtrips() {
        roundtrip(&[]);
        roundtrip(&[0]);
        roundtrip(&[0, 0, 0]);
        roundtrip(&[1, 2, 3]);
        let long: [u8; 520] = core::array::from_fn(|i| (i % 7) as u8);
        roundtrip(&long);
        let nz: [u8; 520] = core::array::from_fn(|i| (i % 255 + 1) as u8);
        roundtrip(&nz);
    }

    #[test]
    fn truncated_and_zero() {
        let mut out = [0u8; 16];
        assert_eq!(
            decode(&[0x05, 0x01, 0x02], &mut out),
            Err(CobsError::Truncated {
                at: 0,
                code: 5,
                len: 3
            })
        );
        assert_eq!(
            decode(&[0x03, 0x00, 0x02], &mut out),
            Err(CobsError::ZeroByte { at: 1 })
        );
    }

    #[test]
    fn small_buffers() {
        let mut out = [0u8; 2];
        assert!(matches!(
            encode(&[1, 2, 3], &mut out),
            Err(CobsError::BufferTooSmall { needed: 4, .. })
        ));
        assert!(matches!(
            decode(&[0x04, 1, 2, 3], &mut out),
            Err(CobsError::BufferTooSmall { .. })
        ));
    }
}
