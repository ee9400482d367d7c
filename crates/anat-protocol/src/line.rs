//! The line and the group exchange's timing of protocol version 2
//! (`docs/protocol.md` §1 and §7): 2 Mbaud 8N1, full duplex with a shared
//! return line; the replies to a [`SyncDuty`](crate::MsgType::SyncDuty) in
//! fixed time slots, in address order.

/// Baud rate: exact on a 16 MHz ATmega16 with U2X = 1, UBRR = 0.
pub const BAUD: u32 = 2_000_000;

/// Bit times per byte (8N1: start, 8 data, stop).
pub const BITS_PER_BYTE: u32 = 10;

/// One byte on the line, ns (5 µs at 2 Mbaud).
pub const BYTE_TIME_NS: u64 = 1_000_000_000 * BITS_PER_BYTE as u64 / BAUD as u64;

/// Bytes each way per millisecond (200 at 2 Mbaud).
pub const BYTES_PER_MS: u64 = 1_000_000 / BYTE_TIME_NS;

/// Byte times from the end of a SyncDuty's delimiter (its stop bit) to the
/// start of slot 0: the first node's turnaround (decoding, sampling, building
/// and COBS-encoding its whole State: the reference firmware, which decodes
/// in its main loop at ~150 cycles a byte, has it ready ~200–300 µs after the
/// delimiter on the simulated chips).
pub const TURNAROUND_BYTES: u64 = 60;

/// Byte times per reply slot: a State (27 bytes on the wire) behind its
/// leading `0x00`, then 4 byte times of guard: the driver's release (≤ 1 T),
/// a start up to 1 T late and the next node's up to 1 T early, and 1 T for a
/// reply stretched by its node's interrupts (measured up to ~8 µs on the
/// simulated chips; with 2 T of guard those overlapped the next slot).
pub const SLOT_BYTES: u64 = 32;

/// When the node at group position `p` (address `p + 1`) starts its reply,
/// ns after the end of the SyncDuty's delimiter.
///
/// ```
/// use anat_protocol::line::slot_start_ns;
/// assert_eq!(slot_start_ns(0), 300_000);
/// assert_eq!(slot_start_ns(1), 460_000);
/// assert_eq!(slot_start_ns(2), 620_000);
/// ```
pub const fn slot_start_ns(p: u8) -> u64 {
    (TURNAROUND_BYTES + p as u64 * SLOT_BYTES) * BYTE_TIME_NS
}

/// Byte times from the start of a group exchange (the command's leading
/// `0x00`) to the end of the last slot, for a command of `command_wire`
/// bytes (delimiter included) and `nodes` replying nodes.
///
/// ```
/// // 3 nodes: 1 + 21 command bytes, the turnaround, 3 slots: 178 byte times = 890 µs.
/// assert_eq!(anat_protocol::line::group_exchange_bytes(21, 3), 178);
/// ```
pub const fn group_exchange_bytes(command_wire: u64, nodes: u64) -> u64 {
    1 + command_wire + TURNAROUND_BYTES + nodes * SLOT_BYTES
}
