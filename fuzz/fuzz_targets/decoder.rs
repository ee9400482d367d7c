//! Fuzz the streaming decoder and the one-shot frame decoder.
//!
//! `cargo +nightly fuzz run decoder` (from `fuzz/` or the repo root).
//! Properties: no panic for any input or chunking; counters add up; every
//! accepted frame re-encodes to exactly the bytes it was decoded from
//! (COBS is bijective at our frame sizes), and decodes to itself again.
#![no_main]

use anat_hw::frame::{Frame, MAX_ENCODED, MAX_WIRE};
use anat_hw::Decoder;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&chunk, bytes)) = data.split_first() else {
        return;
    };
    let chunk = usize::from(chunk % 64) + 1;

    let mut dec = Decoder::new();
    let mut results = 0u64;
    let mut candidate_start = 0usize;
    let mut pos = 0usize;
    for c in bytes.chunks(chunk) {
        for (i, &b) in c.iter().enumerate() {
            let here = pos + i;
            if let Some(r) = dec.push_byte(b) {
                results += 1;
                if let Ok(frame) = r {
                    let candidate = &bytes[candidate_start..=here];
                    let mut buf = [0u8; MAX_WIRE];
                    let n = frame
                        .encode(&mut buf)
                        .expect("accepted frame must re-encode");
                    assert_eq!(&buf[..n], candidate, "decode/encode not inverse");
                    assert_eq!(Frame::decode(&buf[..n]), Ok(frame));
                }
            }
            if b == 0 {
                candidate_start = here + 1;
            }
        }
        pos += c.len();
    }
    let s = *dec.stats();
    assert_eq!(s.bytes, bytes.len() as u64);
    assert_eq!(s.frames + s.errors(), results);
    assert!(core::mem::size_of::<Decoder>() <= MAX_ENCODED + 128);

    // The one-shot decoder on the raw input must not panic either.
    let _ = Frame::decode(bytes);
    let _ = Frame::decode_raw(bytes);
});
