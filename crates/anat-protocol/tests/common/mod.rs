//! Shared test helpers: random valid frames (seeded), stream corruption.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use anat_protocol::frame::MAX_WIRE;
use anat_protocol::{
    Address, ChannelConfig, ChannelState, Config, Frame, Message, MsgType, Nack, NackCode, Pong,
    State, Stats, Status,
};
use rand::Rng;

/// A random valid frame of any type.
pub fn random_frame<R: Rng>(rng: &mut R) -> Frame {
    let t = MsgType::ALL[rng.random_range(0..MsgType::ALL.len())];
    random_frame_of(rng, t)
}

fn duty<R: Rng>(rng: &mut R) -> i16 {
    rng.random_range(-32767..=32767)
}

/// A random valid status word.
pub fn status<R: Rng>(rng: &mut R) -> Status {
    let extra = rng.random::<u16>()
        & (Status::DUTY_LIMITED | Status::ENCODER_WARN | Status::CURRENT_MODE | Status::RX_ERROR);
    let s = match rng.random_range(0..3) {
        0 => 0,
        1 => Status::ENABLED,
        _ => Status::FAULT | (rng.random::<u16>() & Status::FAULT_CAUSES),
    };
    Status(s | extra)
}

/// A random valid frame of type `t`.
pub fn random_frame_of<R: Rng>(rng: &mut R, t: MsgType) -> Frame {
    let msg = match t {
        MsgType::Ping => Message::Ping,
        MsgType::Enable => Message::Enable,
        MsgType::Disable => Message::Disable,
        MsgType::EStop => Message::EStop,
        MsgType::GetState => Message::GetState,
        MsgType::GetStats => Message::GetStats,
        MsgType::SetDuty => Message::SetDuty {
            duty: [duty(rng), duty(rng)],
        },
        MsgType::SetCurrent => Message::SetCurrent {
            current_ma: [duty(rng), duty(rng)],
        },
        MsgType::SyncDuty => {
            let n = rng.random_range(1..=anat_protocol::MAX_GROUP);
            let d: Vec<[i16; 2]> = (0..n).map(|_| [duty(rng), duty(rng)]).collect();
            Message::sync_duty(&d).unwrap()
        }
        MsgType::Configure => Message::Configure(Config {
            watchdog_ms: rng.random_range(1..=10_000),
            channels: [0, 1].map(|_| ChannelConfig {
                duty_limit: rng.random_range(0..=32767),
                current_limit_ma: rng.random_range(0..=32767),
                counts_per_rev: rng.random(),
            }),
        }),
        MsgType::Pong => Message::Pong(Pong {
            protocol_version: rng.random_range(1..=255),
            channels: rng.random_range(1..=2),
            firmware_version: rng.random(),
        }),
        MsgType::State => Message::State(State {
            timestamp_us: rng.random(),
            status: status(rng),
            channels: [0, 1].map(|_| ChannelState {
                encoder: rng.random(),
                current_ma: rng.random(),
            }),
        }),
        MsgType::Ack => Message::Ack {
            request: MsgType::ALL[rng.random_range(0..9)],
        },
        MsgType::Nack => Message::Nack(Nack {
            request: rng.random(),
            code: NackCode::from_code(rng.random_range(1..=6)).unwrap(),
            arg: rng.random(),
        }),
        MsgType::Stats => Message::Stats(Stats {
            rx_frames: rng.random(),
            crc_errors: rng.random(),
            framing_errors: rng.random(),
            rejected: rng.random(),
            watchdog_trips: rng.random(),
        }),
        _ => unreachable!("new message type {t:?}: extend the generator"),
    };
    let address = if t.broadcast_only() || (t.broadcast_allowed() && rng.random_bool(0.2)) {
        Address::BROADCAST
    } else {
        Address::node(rng.random_range(1..=254)).unwrap()
    };
    Frame::new(address, rng.random(), msg)
}

/// Appends the wire bytes of `f` to `out`.
pub fn push_wire(out: &mut Vec<u8>, f: &Frame) {
    let mut b = [0u8; MAX_WIRE];
    let n = f.encode(&mut b).unwrap();
    out.extend_from_slice(&b[..n]);
}

/// Replaces each byte with probability `p` by a different random byte.
/// Returns the number of bytes changed.
pub fn corrupt<R: Rng>(rng: &mut R, bytes: &mut [u8], p: f64) -> usize {
    let mut n = 0;
    for b in bytes {
        if rng.random_bool(p) {
            *b ^= rng.random_range(1..=255u8);
            n += 1;
        }
    }
    n
}
