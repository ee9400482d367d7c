//! Property tests of the codec and the streaming decoder (fixed seeds).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use anat_protocol::frame::{MAX_ENCODED, MAX_WIRE};
use anat_protocol::{Decoder, ErrorKind, Frame, FrameError};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngSeed};
use rand::rngs::SmallRng;
use rand::SeedableRng;

fn config(cases: u32) -> Config {
    Config {
        cases,
        rng_seed: RngSeed::Fixed(0x414E_4154),
        failure_persistence: None,
        ..Config::default()
    }
}

fn frames(seed: u64, n: usize) -> Vec<Frame> {
    let mut rng = SmallRng::seed_from_u64(seed);
    (0..n).map(|_| common::random_frame(&mut rng)).collect()
}

proptest! {
    #![proptest_config(config(2000))]

    /// decode(encode(m)) == m, one-shot and streaming, for random valid frames.
    #[test]
    fn roundtrip(seed in any::<u64>()) {
        let f = frames(seed, 1)[0];
        let mut buf = [0u8; MAX_WIRE];
        let n = f.encode(&mut buf).unwrap();
        prop_assert_eq!(n, f.wire_len());
        prop_assert!(!buf[..n - 1].contains(&0));
        prop_assert_eq!(Frame::decode(&buf[..n]), Ok(f));
        let mut dec = Decoder::new();
        let got: Vec<_> = dec.push(&buf[..n]).collect();
        prop_assert_eq!(got, vec![Ok(f)]);
    }

    /// Encoding into a too-small buffer is an error, never a panic or a partial frame.
    #[test]
    fn small_buffers(seed in any::<u64>(), len in 0usize..MAX_WIRE) {
        let f = frames(seed, 1)[0];
        let mut buf = vec![0u8; len];
        match f.encode(&mut buf) {
            Ok(n) => prop_assert!(n <= len && n == f.wire_len()),
            Err(anat_protocol::EncodeError::BufferTooSmall { needed, available }) => {
                prop_assert!(needed > available && available == len);
            }
            Err(e) => prop_assert!(false, "unexpected {e}"),
        }
    }

    /// Arbitrary bytes in arbitrary chunks: no panic, every byte counted,
    /// and the pending buffer never exceeds its bound.
    #[test]
    fn arbitrary_bytes(bytes in proptest::collection::vec(any::<u8>(), 0..600),
                       chunk in 1usize..64) {
        let mut dec = Decoder::new();
        let mut results = 0u64;
        for c in bytes.chunks(chunk) {
            for r in dec.push(c) {
                results += 1;
                if let Err(e) = r {
                    let _ = e.to_string();
                }
            }
        }
        let s = *dec.stats();
        prop_assert_eq!(s.bytes, bytes.len() as u64);
        prop_assert_eq!(s.frames + s.errors(), results);
        let delimiters = bytes.iter().filter(|&&b| b == 0).count() as u64;
        prop_assert_eq!(results + s.empty, delimiters);
    }

    /// Random garbage between frames: every frame that comes out is one that
    /// was sent (in order), and every frame preceded by a delimiter survives.
    #[test]
    fn garbage_between_frames(seed in any::<u64>(),
                              garbage in proptest::collection::vec(
                                  proptest::collection::vec(any::<u8>(), 0..40), 1..12),
                              lead in any::<bool>(),
                              chunk in 1usize..50) {
        let sent = frames(seed, garbage.len());
        let mut wire = Vec::new();
        let mut must_arrive = Vec::new();
        for (g, f) in garbage.iter().zip(&sent) {
            wire.extend_from_slice(g);
            if lead {
                // A sender's leading delimiter (section 2 of protocol.md):
                // then no frame may be lost.
                wire.push(0);
                must_arrive.push(*f);
            } else if g.is_empty() || g.last() == Some(&0) {
                must_arrive.push(*f);
            }
            common::push_wire(&mut wire, f);
        }
        let mut dec = Decoder::new();
        let mut got = Vec::new();
        for c in wire.chunks(chunk) {
            got.extend(dec.push(c).filter_map(Result::ok));
        }
        // Every frame out is a sent frame, in order (a garbage run that
        // passes the CRC and the range checks would fail this: p ~ 2^-32).
        let mut j = 0;
        for f in &got {
            let k = sent[j..].iter().position(|s| s == f);
            prop_assert!(k.is_some(), "unexpected frame {:?}", f);
            j += k.unwrap() + 1;
        }
        // Frames after a delimiter always survive (garbage merged into a frame
        // without one kills that frame only).
        let mut k = 0;
        for f in &got {
            if k < must_arrive.len() && *f == must_arrive[k] {
                k += 1;
            }
        }
        prop_assert_eq!(k, must_arrive.len());
    }

    /// Chunking never changes the results.
    #[test]
    fn chunking_invariance(seed in any::<u64>(), chunk in 1usize..40) {
        let sent = frames(seed, 8);
        let mut wire = vec![0x12, 0x00, 0x00];
        for f in &sent {
            common::push_wire(&mut wire, f);
            wire.extend_from_slice(&[0x33, 0x44]);
        }
        let mut a = Decoder::new();
        let whole: Vec<_> = a.push(&wire).collect();
        let mut b = Decoder::new();
        let mut parts = Vec::new();
        for c in wire.chunks(chunk) {
            parts.extend(b.push(c));
        }
        prop_assert_eq!(whole, parts);
        prop_assert_eq!(a.stats(), b.stats());
    }
}

#[test]
fn decoder_memory_is_bounded() {
    // The decoder holds one encoded frame at most; nothing grows with input.
    assert!(std::mem::size_of::<Decoder>() <= MAX_ENCODED + 128);
}

#[test]
fn overflow_is_bounded_and_counted_once() {
    let mut dec = Decoder::new();
    let long = vec![0x55u8; 10_000];
    assert_eq!(dec.push(&long).count(), 0);
    assert!(dec.pending() == 10_000);
    let r: Vec<_> = dec.push(&[0]).collect();
    assert_eq!(r, vec![Err(FrameError::Overflow { len: 10_000 })]);
    assert_eq!(dec.stats().overflow, 1);
    // and the decoder is back in sync
    let f = frames(1, 1)[0];
    let mut w = Vec::new();
    common::push_wire(&mut w, &f);
    assert_eq!(dec.push(&w).collect::<Vec<_>>(), vec![Ok(f)]);
}

#[test]
fn every_single_bit_flip_is_detected() {
    // CRC-32C detects every 1-bit error; check it over all frames types and positions.
    for (i, f) in frames(7, 200).iter().enumerate() {
        let mut w = Vec::new();
        common::push_wire(&mut w, f);
        for pos in 0..w.len() {
            for bit in 0..8 {
                let mut c = w.clone();
                c[pos] ^= 1 << bit;
                let mut dec = Decoder::new();
                let ok: Vec<_> = dec.push(&c).filter_map(Result::ok).collect();
                assert!(ok.is_empty(), "frame {i} pos {pos} bit {bit}: {ok:?}");
            }
        }
    }
}

#[test]
fn error_kinds_are_counted_separately() {
    let mut dec = Decoder::new();
    // TooShort, BadCrc
    let _ = dec.push(&[0x03, 0x01, 0x01, 0x01, 0x00]).count();
    let _ = dec.push(&[0x08, 1, 2, 3, 4, 5, 6, 7, 0x00]).count();
    assert_eq!(dec.stats().errors_of(ErrorKind::TooShort), 1);
    assert_eq!(dec.stats().errors_of(ErrorKind::BadCrc), 1);
    assert_eq!(dec.stats().errors(), 2);
    dec.reset_stats();
    assert_eq!(dec.stats().errors(), 0);
}

#[test]
fn dropped_push_iterator_still_consumes() {
    let sent = frames(3, 3);
    let mut wire = Vec::new();
    for f in &sent {
        common::push_wire(&mut wire, f);
    }
    let mut dec = Decoder::new();
    let first = dec.push(&wire).next();
    assert_eq!(first, Some(Ok(sent[0])));
    assert_eq!(dec.stats().frames, 3);
    assert_eq!(dec.pending(), 0);
}
