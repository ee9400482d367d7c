//! Streaming decoder: arbitrary byte chunks in, frames (or counted errors) out.

use crate::error::{ErrorKind, FrameError};
use crate::frame::{Frame, DELIMITER, MAX_ENCODED};

/// Counters of everything a [`Decoder`] has seen. All counters saturate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DecoderStats {
    /// Bytes pushed.
    pub bytes: u64,
    /// Frames decoded successfully.
    pub frames: u64,
    /// Empty frames (consecutive delimiters): idle fill, not an error.
    pub empty: u64,
    /// [`FrameError::Cobs`].
    pub cobs: u64,
    /// [`FrameError::TooShort`].
    pub too_short: u64,
    /// [`FrameError::Overflow`].
    pub overflow: u64,
    /// [`FrameError::BadCrc`].
    pub bad_crc: u64,
    /// [`FrameError::UnknownType`].
    pub unknown_type: u64,
    /// [`FrameError::BadAddress`].
    pub bad_address: u64,
    /// [`FrameError::BadLength`].
    pub bad_length: u64,
    /// [`FrameError::BadValue`].
    pub bad_value: u64,
}

impl DecoderStats {
    /// The counter for errors of kind `kind`.
    pub const fn errors_of(&self, kind: ErrorKind) -> u64 {
        match kind {
            ErrorKind::Cobs => self.cobs,
            ErrorKind::TooShort => self.too_short,
            ErrorKind::Overflow => self.overflow,
            ErrorKind::BadCrc => self.bad_crc,
            ErrorKind::UnknownType => self.unknown_type,
            ErrorKind::BadAddress => self.bad_address,
            ErrorKind::BadLength => self.bad_length,
            ErrorKind::BadValue => self.bad_value,
        }
    }

    /// All dropped frames, every kind.
    pub fn errors(&self) -> u64 {
        ErrorKind::ALL
            .iter()
            .fold(0u64, |acc, &k| acc.saturating_add(self.errors_of(k)))
    }

    fn count(&mut self, kind: ErrorKind) {
        let c = match kind {
            ErrorKind::Cobs => &mut self.cobs,
            ErrorKind::TooShort => &mut self.too_short,
            ErrorKind::Overflow => &mut self.overflow,
            ErrorKind::BadCrc => &mut self.bad_crc,
            ErrorKind::UnknownType => &mut self.unknown_type,
            ErrorKind::BadAddress => &mut self.bad_address,
            ErrorKind::BadLength => &mut self.bad_length,
            ErrorKind::BadValue => &mut self.bad_value,
        };
        *c = c.saturating_add(1);
    }
}

/// Streaming frame decoder with bounded memory ([`MAX_ENCODED`] bytes).
///
/// Bytes up to each `0x00` delimiter form one frame candidate; anything that
/// does not decode is counted in [`DecoderStats`] and dropped, and decoding
/// resumes after the next delimiter. A frame longer than [`MAX_ENCODED`] is
/// dropped as [`FrameError::Overflow`] when its delimiter arrives.
///
/// ```
/// use anat_protocol::{Address, Decoder, Frame, Message};
/// let f = Frame::new(Address::node(1).unwrap(), 9, Message::GetState);
/// let mut wire = [0u8; 64];
/// wire[..5].copy_from_slice(&[0x13, 0x37, 0x00, 0xAA, 0x00]); // garbage
/// let n = f.encode(&mut wire[5..]).unwrap();
/// let mut dec = Decoder::new();
/// let ok: Vec<Frame> = dec.push(&wire[..5 + n]).filter_map(Result::ok).collect();
/// assert_eq!(ok, vec![f]);
/// assert_eq!(dec.stats().errors(), 2);
/// ```
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; MAX_ENCODED],
    len: usize,
    /// Encoded bytes of the current candidate when it overflowed `buf`.
    overflow_len: usize,
    stats: DecoderStats,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder::new()
    }
}

impl Decoder {
    /// An empty decoder.
    pub const fn new() -> Decoder {
        Decoder {
            buf: [0; MAX_ENCODED],
            len: 0,
            overflow_len: 0,
            stats: DecoderStats {
                bytes: 0,
                frames: 0,
                empty: 0,
                cobs: 0,
                too_short: 0,
                overflow: 0,
                bad_crc: 0,
                unknown_type: 0,
                bad_address: 0,
                bad_length: 0,
                bad_value: 0,
            },
        }
    }

    /// Counters so far.
    pub const fn stats(&self) -> &DecoderStats {
        &self.stats
    }

    /// Resets the counters (not the partial frame).
    pub fn reset_stats(&mut self) {
        self.stats = DecoderStats::default();
    }

    /// Discards a partially received frame (e.g. after a port reopen).
    pub fn clear(&mut self) {
        self.len = 0;
        self.overflow_len = 0;
    }

    /// Bytes of the frame currently being received.
    pub const fn pending(&self) -> usize {
        if self.overflow_len > 0 {
            self.overflow_len
        } else {
            self.len
        }
    }

    /// Feeds one byte; returns a result when it completed a frame candidate
    /// (empty candidates yield nothing).
    pub fn push_byte(&mut self, b: u8) -> Option<Result<Frame, FrameError>> {
        self.stats.bytes = self.stats.bytes.saturating_add(1);
        if b != DELIMITER {
            if self.overflow_len > 0 {
                self.overflow_len = self.overflow_len.saturating_add(1);
            } else if let Some(slot) = self.buf.get_mut(self.len) {
                *slot = b;
                self.len += 1;
            } else {
                self.overflow_len = self.len.saturating_add(1);
            }
            return None;
        }
        let result = if self.overflow_len > 0 {
            Err(FrameError::Overflow {
                len: self.overflow_len,
            })
        } else if self.len == 0 {
            self.stats.empty = self.stats.empty.saturating_add(1);
            return None;
        } else {
            Frame::decode(self.buf.get(..self.len).unwrap_or(&[]))
        };
        self.clear();
        match &result {
            Ok(_) => self.stats.frames = self.stats.frames.saturating_add(1),
            Err(e) => self.stats.count(e.kind()),
        }
        Some(result)
    }

    /// Feeds a chunk of bytes; the returned iterator yields one result per
    /// completed frame candidate. If the iterator is dropped before the end,
    /// the remaining bytes are still fed (the decoder state stays in step with
    /// the stream), but the results they complete are only counted, not
    /// returned: drain the iterator.
    pub fn push<'d, 'b>(&'d mut self, bytes: &'b [u8]) -> Push<'d, 'b> {
        Push {
            decoder: self,
            bytes,
        }
    }
}

/// Iterator returned by [`Decoder::push`].
#[derive(Debug)]
pub struct Push<'d, 'b> {
    decoder: &'d mut Decoder,
    bytes: &'b [u8],
}

impl Iterator for Push<'_, '_> {
    type Item = Result<Frame, FrameError>;

    fn next(&mut self) -> Option<Self::Item> {
        while let Some((&b, rest)) = self.bytes.split_first() {
            self.bytes = rest;
            if let Some(r) = self.decoder.push_byte(b) {
                return Some(r);
            }
        }
        None
    }
}

impl Drop for Push<'_, '_> {
    /// Feeds the remaining bytes so that none is lost when the iterator is
    /// dropped early (their results are counted but not returned).
    fn drop(&mut self) {
        for &b in self.bytes {
            let _ = self.decoder.push_byte(b);
        }
    }
}
