//! The emulated node against docs/protocol.md §4–§5, byte-level through
//! `Emulator::receive` (no threads, explicit wall-clock times).
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use anat_core::experiment::anat_rest;
use anat_core::{Model, SimConfig};
use anat_hw::drive::{anat_drives, channel_layout};
use anat_hw::emulator::{Clock, Emulator, EmulatorConfig, EventKind, NodeMode};
use anat_hw::frame::MAX_WIRE;
use anat_hw::{
    Address, ChannelConfig, Config, Decoder, Frame, Message, MsgType, Nack, NackCode, Status,
};

fn emu(clock: Clock) -> Emulator<5> {
    let mut cfg = EmulatorConfig::new(channel_layout(5, 3).unwrap(), clock);
    cfg.record = true;
    Emulator::new(
        &Model::anat(),
        SimConfig::ideal(),
        anat_rest(),
        anat_drives(),
        cfg,
    )
    .unwrap()
}

fn node(n: u8) -> Address {
    Address::node(n).unwrap()
}

/// Sends one frame at `t_us`; returns the replies.
fn tx(e: &mut Emulator<5>, to: Address, seq: u8, m: Message, t_us: u64) -> Vec<Frame> {
    let mut buf = [0u8; MAX_WIRE + 1];
    let n = Frame::new(to, seq, m).encode(&mut buf[1..]).unwrap();
    e.receive(&buf[..n + 1], t_us);
    replies(e)
}

fn replies(e: &mut Emulator<5>) -> Vec<Frame> {
    let bytes = e.take_tx();
    let mut d = Decoder::new();
    let out: Vec<Frame> = d.push(&bytes).map(|r| r.unwrap()).collect();
    out
}

fn one(e: &mut Emulator<5>, to: u8, seq: u8, m: Message, t_us: u64) -> Message {
    let r = tx(e, node(to), seq, m, t_us);
    assert_eq!(r.len(), 1, "{r:?}");
    assert_eq!((r[0].address, r[0].seq), (node(to), seq));
    r[0].message
}

fn nack(request: MsgType, code: NackCode, arg: u8) -> Message {
    Message::Nack(Nack {
        request: request.code(),
        code,
        arg,
    })
}

fn ack(request: MsgType) -> Message {
    Message::Ack { request }
}

#[test]
fn ping_reports_channels_and_protocol() {
    let mut e = emu(Clock::LockStep);
    for (n, ch) in [(1, 2), (2, 2), (3, 1)] {
        match one(&mut e, n, 7, Message::Ping, 0) {
            Message::Pong(p) => assert_eq!((p.protocol_version, p.channels), (2, ch)),
            m => panic!("{m:?}"),
        }
    }
    // A node that does not exist: silence.
    assert!(tx(&mut e, node(9), 1, Message::Ping, 0).is_empty());
}

#[test]
fn state_machine_of_section_5() {
    let mut e = emu(Clock::LockStep);
    let duty = Message::SetDuty { duty: [100, -100] };
    assert_eq!(
        one(&mut e, 1, 1, duty, 0),
        nack(MsgType::SetDuty, NackCode::NotEnabled, 0)
    );
    assert_eq!(one(&mut e, 1, 2, Message::Enable, 0), ack(MsgType::Enable));
    assert_eq!(e.nodes()[0].mode(), NodeMode::Enabled);
    // Configure only in Disabled.
    assert_eq!(
        one(&mut e, 1, 3, Message::Configure(Config::default()), 0),
        nack(MsgType::Configure, NackCode::WrongState, 0)
    );
    match one(&mut e, 1, 4, duty, 1000) {
        Message::State(s) => assert!(s.status.has(Status::ENABLED)),
        m => panic!("{m:?}"),
    }
    assert_eq!(e.nodes()[0].duty(), [100, -100]);
    // SetCurrent: no current loop.
    assert_eq!(
        one(
            &mut e,
            1,
            5,
            Message::SetCurrent { current_ma: [1, 1] },
            1000
        ),
        nack(MsgType::SetCurrent, NackCode::Unsupported, 0x06)
    );
    // EStop latches; Enable and SetDuty refused with the status' low byte.
    assert_eq!(one(&mut e, 1, 6, Message::EStop, 1000), ack(MsgType::EStop));
    let low = (Status::FAULT | Status::FAULT_ESTOP) as u8;
    assert_eq!(
        one(&mut e, 1, 7, Message::Enable, 1000),
        nack(MsgType::Enable, NackCode::FaultLatched, low)
    );
    assert_eq!(
        one(&mut e, 1, 8, duty, 1000),
        nack(MsgType::SetDuty, NackCode::FaultLatched, low)
    );
    assert_eq!(e.nodes()[0].duty(), [0, 0]);
    // Disable clears it.
    assert_eq!(
        one(&mut e, 1, 9, Message::Disable, 1000),
        ack(MsgType::Disable)
    );
    match one(&mut e, 1, 10, Message::GetState, 1000) {
        Message::State(s) => assert_eq!(s.status.0 & !Status::RX_ERROR, 0),
        m => panic!("{m:?}"),
    }
    // Broadcast: acted on, never answered.
    assert!(tx(&mut e, Address::BROADCAST, 11, Message::Enable, 2000).is_empty());
    assert!(e.nodes().iter().all(|n| n.mode() == NodeMode::Enabled));
    assert!(tx(&mut e, Address::BROADCAST, 12, Message::EStop, 2000).is_empty());
    assert!(e.nodes().iter().all(|n| n.mode() == NodeMode::Fault));
}

#[test]
fn duty_limit_and_one_channel_node() {
    let mut e = emu(Clock::LockStep);
    let cfg = Config {
        watchdog_ms: 100,
        channels: [
            ChannelConfig {
                duty_limit: 1000,
                current_limit_ma: 0,
                counts_per_rev: 400,
            },
            ChannelConfig {
                duty_limit: 32767,
                current_limit_ma: 0,
                counts_per_rev: 400,
            },
        ],
    };
    assert_eq!(
        one(&mut e, 2, 1, Message::Configure(cfg), 0),
        ack(MsgType::Configure)
    );
    one(&mut e, 2, 2, Message::Enable, 0);
    one(&mut e, 2, 3, Message::SetDuty { duty: [5000, -20] }, 0);
    assert_eq!(e.nodes()[1].duty(), [1000, -20]);
    match one(&mut e, 2, 4, Message::GetState, 0) {
        Message::State(s) => assert!(s.status.has(Status::DUTY_LIMITED)),
        m => panic!("{m:?}"),
    }
    // Node 3 has one channel: duty1 must be 0.
    one(&mut e, 3, 5, Message::Enable, 0);
    assert_eq!(
        one(&mut e, 3, 6, Message::SetDuty { duty: [10, 1] }, 0),
        nack(MsgType::SetDuty, NackCode::BadValue, 2)
    );
}

#[test]
fn watchdog_expires_only_without_set_points() {
    let mut e = emu(Clock::LockStep);
    one(&mut e, 1, 1, Message::Enable, 0);
    // Fed at 40 ms by a SetDuty; Ping and GetState do not feed.
    one(&mut e, 1, 2, Message::SetDuty { duty: [1, 1] }, 40_000);
    one(&mut e, 1, 3, Message::Ping, 80_000);
    one(&mut e, 1, 4, Message::GetState, 85_000);
    e.check_watchdogs(89_999);
    assert_eq!(e.nodes()[0].mode(), NodeMode::Enabled);
    e.check_watchdogs(90_000);
    assert_eq!(e.nodes()[0].mode(), NodeMode::Fault);
    let ev = e.take_events();
    assert!(ev.iter().any(|x| x.node == 1
        && x.kind
            == EventKind::Watchdog {
                since_feed_us: 50_000
            }));
    match one(&mut e, 1, 5, Message::GetState, 90_001) {
        Message::State(s) => {
            assert!(s.status.has(Status::FAULT | Status::FAULT_WATCHDOG));
            assert_eq!(e.nodes()[0].duty(), [0, 0]);
        }
        m => panic!("{m:?}"),
    }
    match one(&mut e, 1, 6, Message::GetStats, 90_002) {
        Message::Stats(s) => assert_eq!(s.watchdog_trips, 1),
        m => panic!("{m:?}"),
    }
}

#[test]
fn bad_frames_are_counted_never_acted_on() {
    let mut e = emu(Clock::LockStep);
    one(&mut e, 1, 1, Message::Enable, 0);
    let mut buf = [0u8; MAX_WIRE + 1];
    let n = Frame::new(
        node(1),
        2,
        Message::SetDuty {
            duty: [30000, 30000],
        },
    )
    .encode(&mut buf[1..])
    .unwrap();
    // Every single-byte corruption of the frame body: dropped.
    for i in 1..n {
        let mut b = buf;
        b[i] ^= 0x40;
        if b[i] == 0 {
            continue;
        }
        e.receive(&b[..n + 1], 0);
        assert!(replies(&mut e).is_empty(), "byte {i}");
        assert_eq!(e.nodes()[0].duty(), [0, 0], "byte {i}");
    }
    assert!(e.log().applied.is_empty());
    let s = *e.nodes()[0].stats();
    assert!(s.crc_errors + s.framing_errors >= (n - 2) as u16, "{s:?}");
    // A good-CRC frame with a bad value gets Nack BadValue with the offset.
    let mut raw = [0x01u8, 0x05, 3, 0x00, 0x80, 0, 0, 0, 0, 0, 0];
    let crc = anat_hw::crc::crc32c(&raw[..7]);
    raw[7..11].copy_from_slice(&crc.to_le_bytes());
    let mut wire = [0u8; 16];
    let m = anat_hw::cobs::encode(&raw, &mut wire[1..]).unwrap();
    e.receive(&wire[..m + 2], 0);
    let r = replies(&mut e);
    assert_eq!(r[0].message, nack(MsgType::SetDuty, NackCode::BadValue, 0));
    match one(&mut e, 1, 4, Message::GetState, 0) {
        Message::State(s) => assert!(s.status.has(Status::RX_ERROR)),
        m => panic!("{m:?}"),
    }
}

#[test]
fn lock_step_advances_once_per_round() {
    let mut e = emu(Clock::LockStep);
    tx(&mut e, Address::BROADCAST, 1, Message::Enable, 0);
    for round in 0..5u8 {
        for n in 1..=3 {
            let duty = [0, 0];
            one(&mut e, n, round * 3 + n, Message::SetDuty { duty }, 0);
        }
        assert_eq!(e.steps(), u64::from(round) + 1);
    }
    // A lost command for node 3: node 1's next set-point closes the round.
    one(&mut e, 1, 100, Message::SetDuty { duty: [0, 0] }, 0);
    one(&mut e, 2, 101, Message::SetDuty { duty: [0, 0] }, 0);
    one(&mut e, 1, 102, Message::SetDuty { duty: [0, 0] }, 0);
    assert_eq!(e.steps(), 6);
    // Timestamps are plant time.
    match one(&mut e, 2, 103, Message::GetState, 0) {
        Message::State(s) => assert_eq!(s.timestamp_us, 6000),
        m => panic!("{m:?}"),
    }
}

#[test]
fn motors_drive_the_plant_and_encoders_count() {
    let mut e = emu(Clock::LockStep);
    tx(&mut e, Address::BROADCAST, 1, Message::Enable, 0);
    let counts = |e: &mut Emulator<5>| match one(e, 2, 9, Message::GetState, 0) {
        Message::State(s) => (s.channels[0].encoder, s.channels[0].current_ma),
        m => panic!("{m:?}"),
    };
    let (c0, _) = counts(&mut e);
    // joint 3 = node 2 channel 0: +20 % duty for 100 ms.
    for k in 0..100u8 {
        one(&mut e, 1, k, Message::SetDuty { duty: [0, 0] }, 0);
        one(&mut e, 2, k, Message::SetDuty { duty: [6553, 0] }, 0);
        one(&mut e, 3, k, Message::SetDuty { duty: [0, 0] }, 0);
    }
    let (c1, ma) = counts(&mut e);
    let q = e.simulator().q()[2];
    assert!(q > anat_rest()[2] + 0.01, "joint 3 moved: {q}");
    // floor(q · 400 counts/rev · 100 / 2π): the documented drive of joint 3,
    // not `Drive::counts`.
    let expect = (q * 400.0 * 100.0 / std::f64::consts::TAU).floor() as i32;
    assert_eq!(c1, expect);
    assert!(c1 > c0);
    // 4.8 V into 2 Ω minus back-EMF: positive, below the 2.4 A stall current.
    assert!(ma > 0 && ma < 2400, "{ma}");
    // The lift's brake holds it while node 1 is disabled.
    tx(&mut e, Address::BROADCAST, 2, Message::Disable, 0);
    let z = e.simulator().q()[0];
    tx(&mut e, Address::BROADCAST, 3, Message::Enable, 0);
    for k in 0..3u8 {
        for n in 2..=3 {
            one(&mut e, n, k, Message::SetDuty { duty: [0, 0] }, 0);
        }
        one(&mut e, 1, 200 + k, Message::Disable, 0);
    }
    assert_eq!(e.simulator().q()[0], z);
}

/// Protocol version 2's group exchange (§4 SyncDuty, §7): one broadcast
/// carries every node's duties; each node of the group applies its own entry
/// and answers with one State carrying the command's seq, in address order;
/// a node past the group neither acts nor answers; a node not enabled
/// answers in its slot with the Nack a SetDuty would get.
#[test]
fn sync_duty_answers_in_address_order() {
    let mut e = emu(Clock::LockStep);
    let sync = |d: &[[i16; 2]]| Message::sync_duty(d).unwrap();
    // Node 2 not enabled yet: Nack NotEnabled in its slot.
    for n in [1, 3] {
        one(&mut e, n, 1, Message::Enable, 0);
    }
    let r = tx(
        &mut e,
        Address::BROADCAST,
        40,
        sync(&[[100, -100], [200, -200], [300, 0]]),
        0,
    );
    let from: Vec<u8> = r.iter().map(|f| f.address.get()).collect();
    assert_eq!(from, [1, 2, 3]);
    assert!(r.iter().all(|f| f.seq == 40));
    assert!(matches!(r[0].message, Message::State(_)));
    assert_eq!(
        r[1].message,
        nack(MsgType::SyncDuty, NackCode::NotEnabled, 0)
    );
    assert!(matches!(r[2].message, Message::State(_)));
    assert_eq!(e.nodes()[0].duty(), [100, -100]);
    assert_eq!(e.nodes()[1].duty(), [0, 0]);
    assert_eq!(e.nodes()[2].duty(), [300, 0]);
    // A group of 2: node 3 is not in it (keeps its duty, stays silent).
    one(&mut e, 2, 2, Message::Enable, 0);
    let r = tx(&mut e, Address::BROADCAST, 41, sync(&[[-5, 5], [6, -6]]), 0);
    let from: Vec<u8> = r.iter().map(|f| f.address.get()).collect();
    assert_eq!(from, [1, 2]);
    assert_eq!(e.nodes()[1].duty(), [6, -6]);
    assert_eq!(e.nodes()[2].duty(), [300, 0]);
    // One-channel node 3 refuses a duty on its missing channel, in its slot.
    let r = tx(
        &mut e,
        Address::BROADCAST,
        42,
        sync(&[[0, 0], [0, 0], [7, 1]]),
        0,
    );
    assert_eq!(r[2].message, nack(MsgType::SyncDuty, NackCode::BadValue, 2));
    // Disabled again, the group gets Nacks, never a duty applied.
    let r = tx(&mut e, Address::BROADCAST, 43, Message::Disable, 0);
    assert!(r.is_empty(), "broadcast Disable: no reply");
    let r = tx(
        &mut e,
        Address::BROADCAST,
        44,
        sync(&[[9, 9], [9, 9], [9, 0]]),
        0,
    );
    assert_eq!(r.len(), 3);
    assert!(r
        .iter()
        .all(|f| f.message == nack(MsgType::SyncDuty, NackCode::NotEnabled, 0)));
}
