//! Errors of encoding and decoding frames.

use crate::cobs::CobsError;
use crate::message::MsgType;
use core::fmt;

/// Why a received frame was dropped. Each variant carries the evidence.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// The COBS structure is broken (a code byte runs past the frame end).
    Cobs(CobsError),
    /// The decoded frame is shorter than header + CRC.
    TooShort {
        /// Decoded length in bytes.
        len: usize,
    },
    /// More bytes than [`MAX_ENCODED`](crate::frame::MAX_ENCODED) arrived before a delimiter.
    Overflow {
        /// Encoded bytes seen before the delimiter.
        len: usize,
    },
    /// CRC-32C mismatch.
    BadCrc {
        /// CRC carried by the frame.
        received: u32,
        /// CRC computed over the frame.
        computed: u32,
    },
    /// The type code is not defined.
    UnknownType {
        /// The type code.
        code: u8,
    },
    /// Address 0, broadcast on a type that does not allow it, or a reply
    /// from the broadcast address.
    BadAddress {
        /// The address byte.
        address: u8,
        /// The frame's type.
        msg_type: MsgType,
    },
    /// The payload length does not match the type.
    BadLength {
        /// The frame's type.
        msg_type: MsgType,
        /// Payload length the type requires.
        expected: usize,
        /// Payload length received.
        actual: usize,
    },
    /// A field is out of range.
    BadValue {
        /// The frame's type.
        msg_type: MsgType,
        /// Field name.
        field: &'static str,
        /// Byte offset of the field in the payload.
        offset: usize,
    },
}

/// The kind of a [`FrameError`], without its evidence (for counters and test vectors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ErrorKind {
    /// [`FrameError::Cobs`].
    Cobs,
    /// [`FrameError::TooShort`].
    TooShort,
    /// [`FrameError::Overflow`].
    Overflow,
    /// [`FrameError::BadCrc`].
    BadCrc,
    /// [`FrameError::UnknownType`].
    UnknownType,
    /// [`FrameError::BadAddress`].
    BadAddress,
    /// [`FrameError::BadLength`].
    BadLength,
    /// [`FrameError::BadValue`].
    BadValue,
}

impl ErrorKind {
    /// Every kind.
    pub const ALL: [ErrorKind; 8] = [
        ErrorKind::Cobs,
        ErrorKind::TooShort,
        ErrorKind::Overflow,
        ErrorKind::BadCrc,
        ErrorKind::UnknownType,
        ErrorKind::BadAddress,
        ErrorKind::BadLength,
        ErrorKind::BadValue,
    ];

    /// Name used in `docs/protocol.md` and the test-vector file.
    pub const fn name(self) -> &'static str {
        match self {
            ErrorKind::Cobs => "Cobs",
            ErrorKind::TooShort => "TooShort",
            ErrorKind::Overflow => "Overflow",
            ErrorKind::BadCrc => "BadCrc",
            ErrorKind::UnknownType => "UnknownType",
            ErrorKind::BadAddress => "BadAddress",
            ErrorKind::BadLength => "BadLength",
            ErrorKind::BadValue => "BadValue",
        }
    }

    /// The kind with the given [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<ErrorKind> {
        ErrorKind::ALL.into_iter().find(|k| k.name() == name)
    }
}

impl FrameError {
    /// The kind of this error.
    pub const fn kind(&self) -> ErrorKind {
        match self {
            FrameError::Cobs(_) => ErrorKind::Cobs,
            FrameError::TooShort { .. } => ErrorKind::TooShort,
            FrameError::Overflow { .. } => ErrorKind::Overflow,
            FrameError::BadCrc { .. } => ErrorKind::BadCrc,
            FrameError::UnknownType { .. } => ErrorKind::UnknownType,
            FrameError::BadAddress { .. } => ErrorKind::BadAddress,
            FrameError::BadLength { .. } => ErrorKind::BadLength,
            FrameError::BadValue { .. } => ErrorKind::BadValue,
        }
    }
}

impl fmt::Display for CobsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            CobsError::BufferTooSmall { needed, available } => {
                write!(f, "COBS buffer too small: need {needed}, have {available}")
            }
            CobsError::ZeroByte { at } => write!(f, "zero byte inside COBS frame at {at}"),
            CobsError::Truncated { at, code, len } => write!(
                f,
                "COBS code 0x{code:02X} at {at} runs past the frame end ({len} bytes)"
            ),
        }
    }
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FrameError::Cobs(e) => write!(f, "bad framing: {e}"),
            FrameError::TooShort { len } => write!(f, "frame too short: {len} bytes"),
            FrameError::Overflow { len } => {
                write!(f, "frame overflow: {len} bytes before a delimiter")
            }
            FrameError::BadCrc { received, computed } => write!(
                f,
                "CRC mismatch: received 0x{received:08X}, computed 0x{computed:08X}"
            ),
            FrameError::UnknownType { code } => write!(f, "unknown message type 0x{code:02X}"),
            FrameError::BadAddress { address, msg_type } => write!(
                f,
                "address 0x{address:02X} not allowed for {}",
                msg_type.name()
            ),
            FrameError::BadLength {
                msg_type,
                expected,
                actual,
            } => write!(
                f,
                "{} payload is {actual} bytes, expected {expected}",
                msg_type.name()
            ),
            FrameError::BadValue {
                msg_type,
                field,
                offset,
            } => write!(
                f,
                "{} field {field} (payload offset {offset}) out of range",
                msg_type.name()
            ),
        }
    }
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum EncodeError {
    /// The output buffer is too small.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
        /// Bytes available.
        available: usize,
    },
    /// Broadcast address on a type that does not allow it, or a reply to broadcast.
    BadAddress {
        /// The address byte.
        address: u8,
        /// The message type.
        msg_type: MsgType,
    },
    /// A field is out of range.
    BadValue {
        /// The message type.
        msg_type: MsgType,
        /// Field name.
        field: &'static str,
        /// Byte offset of the field in the payload.
        offset: usize,
    },
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EncodeError::BufferTooSmall { needed, available } => {
                write!(
                    f,
                    "output buffer too small: need {needed}, have {available}"
                )
            }
            EncodeError::BadAddress { address, msg_type } => write!(
                f,
                "address 0x{address:02X} not allowed for {}",
                msg_type.name()
            ),
            EncodeError::BadValue {
                msg_type,
                field,
                offset,
            } => write!(
                f,
                "{} field {field} (payload offset {offset}) out of range",
                msg_type.name()
            ),
        }
    }
}

impl core::error::Error for FrameError {}
impl core::error::Error for EncodeError {}
impl core::error::Error for CobsError {}
