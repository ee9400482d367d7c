//! Random byte corruption at 1 %: no corrupt frame may ever be accepted.
//!
//! `corruption_1e5` runs in the normal suite. The long soak is ignored:
//! `cargo test --release -p anat-protocol --test corruption -- --ignored --nocapture`.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

mod common;

use anat_protocol::{Decoder, DecoderStats, Frame};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};
use std::collections::VecDeque;

#[derive(Debug, Default)]
struct Report {
    sent: u64,
    bytes: u64,
    corrupted_bytes: u64,
    accepted: u64,
    accepted_corrupt: u64,
    stats: DecoderStats,
}

/// Sends `n` random frames in bursts of three (each burst led by a `0x00`, as
/// the host does every cycle), corrupts each byte with probability `p`, feeds
/// the stream in random chunks, and checks every decoded frame against the
/// frames sent: it must be one of them, in order.
fn soak(n: u64, p: f64, seed: u64) -> Report {
    let mut rng = SmallRng::seed_from_u64(seed);
    let mut dec = Decoder::new();
    let mut window: VecDeque<Frame> = VecDeque::new();
    let mut r = Report::default();
    let mut wire = Vec::with_capacity(4096);
    while r.sent < n {
        wire.clear();
        for _ in 0..64 {
            wire.extend_from_slice(&[anat_protocol::frame::DELIMITER]);
            for _ in 0..3 {
                let f = common::random_frame(&mut rng);
                common::push_wire(&mut wire, &f);
                window.push_back(f);
                r.sent += 1;
            }
        }
        r.corrupted_bytes += common::corrupt(&mut rng, &mut wire, p) as u64;
        r.bytes += wire.len() as u64;
        let mut at = 0;
        while at < wire.len() {
            let len = rng.random_range(1..=64).min(wire.len() - at);
            for got in dec.push(&wire[at..at + len]).filter_map(Result::ok) {
                r.accepted += 1;
                match window.iter().position(|f| *f == got) {
                    Some(k) => {
                        window.drain(..=k);
                    }
                    None => {
                        r.accepted_corrupt += 1;
                        eprintln!("ACCEPTED CORRUPT FRAME: {got:?}");
                    }
                }
            }
            at += len;
        }
        // Frames older than a few positions can no longer complete.
        while window.len() > 8 {
            window.pop_front();
        }
    }
    r.stats = *dec.stats();
    r
}

fn check(r: &Report, p: f64) {
    eprintln!("{r:#?}");
    assert_eq!(r.accepted_corrupt, 0);
    assert_eq!(r.stats.frames, r.accepted);
    assert!(r.stats.bytes == r.bytes);
    // Sanity: the corruption really happened at the requested rate, and most
    // uncorrupted frames got through.
    let rate = r.corrupted_bytes as f64 / r.bytes as f64;
    assert!((rate - p).abs() < 0.1 * p, "corruption rate {rate}");
    assert!(r.stats.bad_crc > 0 && r.stats.errors() > r.sent / 20);
    assert!(r.accepted as f64 > 0.8 * r.sent as f64, "{}", r.accepted);
}

#[test]
fn corruption_1e5() {
    let r = soak(100_000, 0.01, 0xC0FF_EE00);
    check(&r, 0.01);
}

#[test]
fn corruption_heavy_10_percent() {
    let r = soak(30_000, 0.10, 0xBAD5EED);
    eprintln!("{r:#?}");
    assert_eq!(r.accepted_corrupt, 0);
    assert!(r.stats.errors() > r.sent / 2);
}

#[test]
#[ignore = "long soak (1e7 frames, ~3 s in release); run with --ignored"]
fn corruption_soak_1e7() {
    // ANAT_HW_SOAK_FRAMES overrides the count (at least 1e7).
    let n = std::env::var("ANAT_HW_SOAK_FRAMES")
        .ok()
        .and_then(|s| s.parse::<u64>().ok())
        .map_or(10_000_000, |n| n.max(10_000_000));
    let r = soak(n, 0.01, 0x50A4_0001);
    check(&r, 0.01);
}
