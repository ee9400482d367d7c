//! Frame layout, addressing, encoding and one-shot decoding.
//!
//! ```text
//! raw frame:  addr:u8  type:u8  seq:u8  payload[N]  crc32c:u32le
//!             \______________ CRC covers ____________/
//! on the wire: COBS(raw frame)  0x00
//! ```

use crate::cobs;
use crate::crc::crc32c;
use crate::error::{EncodeError, FrameError};
use crate::message::{Message, MsgType, GROUP_ENTRY, MAX_GROUP};

/// Header bytes: address, type, sequence number.
pub const HEADER_LEN: usize = 3;
/// CRC bytes.
pub const CRC_LEN: usize = 4;
/// Largest payload a receiver must buffer (the largest defined one is 18).
pub const MAX_PAYLOAD: usize = 24;
/// Largest raw frame: header + payload + CRC.
pub const MAX_RAW: usize = HEADER_LEN + MAX_PAYLOAD + CRC_LEN;
/// Largest COBS-encoded frame, without the delimiter. Longer input is an overflow.
pub const MAX_ENCODED: usize = MAX_RAW + 1;
/// Largest frame on the wire, including the delimiter.
pub const MAX_WIRE: usize = MAX_ENCODED + 1;
/// Smallest raw frame (empty payload).
pub const MIN_RAW: usize = HEADER_LEN + CRC_LEN;
/// The frame delimiter.
pub const DELIMITER: u8 = 0x00;

/// A node address: `1..=254` for a node, `255` for broadcast; `0` is invalid.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Address(u8);

impl Address {
    /// The broadcast address (`0xFF`); broadcast frames are never answered.
    pub const BROADCAST: Address = Address(0xFF);

    /// Node address `n`, or `None` for `0` and `255`.
    ///
    /// ```
    /// use anat_protocol::Address;
    /// assert_eq!(Address::node(3).map(|a| a.get()), Some(3));
    /// assert!(Address::node(0).is_none());
    /// assert!(Address::node(255).is_none());
    /// ```
    pub const fn node(n: u8) -> Option<Address> {
        match n {
            0 | 0xFF => None,
            _ => Some(Address(n)),
        }
    }

    /// The address with byte value `b` (node or broadcast), `None` for `0`.
    pub const fn from_byte(b: u8) -> Option<Address> {
        match b {
            0 => None,
            _ => Some(Address(b)),
        }
    }

    /// The address byte.
    pub const fn get(self) -> u8 {
        self.0
    }

    /// `true` for [`Address::BROADCAST`].
    pub const fn is_broadcast(self) -> bool {
        self.0 == 0xFF
    }
}

/// An addressed, sequenced message. For commands the address is the
/// destination node, for replies the source node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame {
    /// Destination (command) or source (reply).
    pub address: Address,
    /// Sequence number; a reply echoes the request's.
    pub seq: u8,
    /// The message.
    pub message: Message,
}

fn address_ok(address: Address, t: MsgType) -> bool {
    if address.is_broadcast() {
        t.broadcast_allowed()
    } else {
        !t.broadcast_only()
    }
}

impl Frame {
    /// A frame.
    pub const fn new(address: Address, seq: u8, message: Message) -> Frame {
        Frame {
            address,
            seq,
            message,
        }
    }

    /// Bytes this frame takes on the wire, delimiter included.
    pub const fn wire_len(&self) -> usize {
        self.message.wire_len()
    }

    fn check(&self) -> Result<MsgType, EncodeError> {
        let t = self.message.msg_type();
        if !address_ok(self.address, t) {
            return Err(EncodeError::BadAddress {
                address: self.address.get(),
                msg_type: t,
            });
        }
        self.message.validate().map_err(|b| EncodeError::BadValue {
            msg_type: t,
            field: b.field,
            offset: b.offset,
        })?;
        Ok(t)
    }

    /// Writes the raw frame (header, payload, CRC; no COBS) into `out` and
    /// returns its length.
    ///
    /// ```
    /// use anat_protocol::{Address, Frame, Message};
    /// let f = Frame::new(Address::node(1).unwrap(), 7, Message::Ping);
    /// let mut raw = [0u8; anat_protocol::frame::MAX_RAW];
    /// let n = f.encode_raw(&mut raw)?;
    /// assert_eq!(&raw[..3], &[0x01, 0x01, 0x07]);
    /// assert_eq!(n, 7);
    /// # Ok::<(), anat_protocol::EncodeError>(())
    /// ```
    pub fn encode_raw(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let t = self.check()?;
        let needed = HEADER_LEN + self.message.payload_len() + CRC_LEN;
        if out.len() < needed {
            return Err(EncodeError::BufferTooSmall {
                needed,
                available: out.len(),
            });
        }
        out[0] = self.address.get();
        out[1] = t.code();
        out[2] = self.seq;
        let n = self
            .message
            .write_payload(&mut out[HEADER_LEN..needed - CRC_LEN])
            .ok_or(EncodeError::BufferTooSmall {
                needed,
                available: out.len(),
            })?;
        let end = HEADER_LEN + n;
        let crc = crc32c(&out[..end]);
        out[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
        Ok(end + CRC_LEN)
    }

    /// Writes the frame as it goes on the wire, `COBS(raw) 0x00`, into `out`
    /// and returns its length ([`Frame::wire_len`]). No allocation.
    ///
    /// ```
    /// use anat_protocol::{Address, Frame, Message};
    /// let f = Frame::new(Address::node(2).unwrap(), 1, Message::SetDuty { duty: [16384, -16384] });
    /// let mut buf = [0u8; anat_protocol::frame::MAX_WIRE];
    /// let n = f.encode(&mut buf)?;
    /// assert_eq!(n, 13);
    /// assert_eq!(buf[n - 1], 0x00);
    /// assert_eq!(Frame::decode(&buf[..n]), Ok(f));
    /// # Ok::<(), anat_protocol::EncodeError>(())
    /// ```
    pub fn encode(&self, out: &mut [u8]) -> Result<usize, EncodeError> {
        let mut raw = [0u8; MAX_RAW];
        let n = self.encode_raw(&mut raw)?;
        let needed = cobs::max_encoded_len(n) + 1;
        if out.len() < needed {
            return Err(EncodeError::BufferTooSmall {
                needed,
                available: out.len(),
            });
        }
        let m = cobs::encode(&raw[..n], out).map_err(|_| EncodeError::BufferTooSmall {
            needed,
            available: out.len(),
        })?;
        out[m] = DELIMITER;
        Ok(m + 1)
    }

    /// Decodes one frame from its wire bytes: the COBS-encoded frame, with or
    /// without the trailing `0x00` delimiter.
    pub fn decode(wire: &[u8]) -> Result<Frame, FrameError> {
        let enc = match wire.split_last() {
            Some((&DELIMITER, rest)) => rest,
            _ => wire,
        };
        if enc.len() > MAX_ENCODED {
            return Err(FrameError::Overflow { len: enc.len() });
        }
        let mut raw = [0u8; MAX_RAW];
        let n = cobs::decode(enc, &mut raw).map_err(FrameError::Cobs)?;
        Frame::decode_raw(&raw[..n])
    }

    /// Decodes a raw (COBS-decoded) frame: header, payload, CRC. Checks, in
    /// this order: length ≥ 7, CRC, type, address, payload length, field ranges.
    pub fn decode_raw(raw: &[u8]) -> Result<Frame, FrameError> {
        if raw.len() < MIN_RAW {
            return Err(FrameError::TooShort { len: raw.len() });
        }
        let (body, crc_bytes) = raw.split_at(raw.len() - CRC_LEN);
        let mut rb = [0u8; CRC_LEN];
        rb.copy_from_slice(crc_bytes);
        let received = u32::from_le_bytes(rb);
        let computed = crc32c(body);
        if received != computed {
            return Err(FrameError::BadCrc { received, computed });
        }
        let (header, payload) = body.split_at(HEADER_LEN);
        let (addr, code, seq) = (header[0], header[1], header[2]);
        let t = MsgType::from_code(code).ok_or(FrameError::UnknownType { code })?;
        let address = Address::from_byte(addr)
            .filter(|&a| address_ok(a, t))
            .ok_or(FrameError::BadAddress {
                address: addr,
                msg_type: t,
            })?;
        if !t.payload_len_ok(payload.len()) {
            // For a SyncDuty: the nearest whole group (at least one node).
            let expected = match t {
                MsgType::SyncDuty => {
                    (payload.len() / GROUP_ENTRY).clamp(1, MAX_GROUP) * GROUP_ENTRY
                }
                _ => t.payload_len(),
            };
            return Err(FrameError::BadLength {
                msg_type: t,
                expected,
                actual: payload.len(),
            });
        }
        let bad = |b: crate::message::BadField| FrameError::BadValue {
            msg_type: t,
            field: b.field,
            offset: b.offset,
        };
        let message = Message::read_payload(t, payload).map_err(bad)?;
        message.validate().map_err(bad)?;
        Ok(Frame {
            address,
            seq,
            message,
        })
    }
}
