//! Byte-level test vectors shared with the C firmware (`tests/data/vectors.txt`).
//!
//! `vectors_file_is_current` regenerates the expected file text from the
//! vector definitions below with this crate's encoder and compares it to the
//! committed file; run with `ANAT_HW_REGEN_VECTORS=1` to rewrite it.
//! `vectors_file_roundtrip` parses the committed file the way the C test does
//! and checks encode/decode byte for byte.
//! `vectors_agree_with_independent_crc_and_cobs` checks the committed bytes
//! against the `crc` and `cobs` crates, so the encoder is not its own judge.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use anat_protocol::crc::crc32c;
use anat_protocol::frame::{MAX_RAW, MAX_WIRE};
use anat_protocol::{
    Address, ChannelConfig, ChannelState, Config, Decoder, ErrorKind, Frame, Message, MsgType,
    Nack, NackCode, Pong, State, Stats, Status,
};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

fn path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/vectors.txt")
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect()
}

fn unhex(s: &str) -> Vec<u8> {
    assert!(s.len().is_multiple_of(2), "odd hex length: {s}");
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn node(n: u8) -> Address {
    Address::node(n).unwrap()
}

/// Payload fields of a message as `key=value` tokens (the file's field order).
fn fields(m: &Message) -> Vec<(&'static str, String)> {
    let d = |v: i64| v.to_string();
    match m {
        Message::Ping
        | Message::Enable
        | Message::Disable
        | Message::EStop
        | Message::GetState
        | Message::GetStats => vec![],
        Message::SetDuty { duty } => {
            vec![("duty0", d(duty[0].into())), ("duty1", d(duty[1].into()))]
        }
        Message::SetCurrent { current_ma } => vec![
            ("cur0", d(current_ma[0].into())),
            ("cur1", d(current_ma[1].into())),
        ],
        Message::Configure(c) => vec![
            ("watchdog_ms", d(c.watchdog_ms.into())),
            ("duty_limit0", d(c.channels[0].duty_limit.into())),
            ("current_limit0", d(c.channels[0].current_limit_ma.into())),
            ("cpr0", d(c.channels[0].counts_per_rev.into())),
            ("duty_limit1", d(c.channels[1].duty_limit.into())),
            ("current_limit1", d(c.channels[1].current_limit_ma.into())),
            ("cpr1", d(c.channels[1].counts_per_rev.into())),
        ],
        Message::Pong(p) => vec![
            ("protocol", d(p.protocol_version.into())),
            ("channels", d(p.channels.into())),
            ("fw", format!("0x{:04X}", p.firmware_version)),
        ],
        Message::State(s) => vec![
            ("t_us", d(s.timestamp_us.into())),
            ("status", format!("0x{:04X}", s.status.0)),
            ("enc0", d(s.channels[0].encoder.into())),
            ("cur0", d(s.channels[0].current_ma.into())),
            ("enc1", d(s.channels[1].encoder.into())),
            ("cur1", d(s.channels[1].current_ma.into())),
        ],
        Message::SyncDuty { nodes, duty } => {
            const KEYS: [[&str; 2]; 6] = [
                ["node1_duty0", "node1_duty1"],
                ["node2_duty0", "node2_duty1"],
                ["node3_duty0", "node3_duty1"],
                ["node4_duty0", "node4_duty1"],
                ["node5_duty0", "node5_duty1"],
                ["node6_duty0", "node6_duty1"],
            ];
            let mut v = vec![];
            for a in 0..usize::from(*nodes) {
                v.push((KEYS[a][0], d(duty[a][0].into())));
                v.push((KEYS[a][1], d(duty[a][1].into())));
            }
            v
        }
        Message::Ack { request } => vec![("request", format!("0x{:02X}", request.code()))],
        Message::Nack(n) => vec![
            ("request", format!("0x{:02X}", n.request)),
            ("code", d((n.code as u8).into())),
            ("arg", d(n.arg.into())),
        ],
        Message::Stats(s) => vec![
            ("rx", d(s.rx_frames.into())),
            ("crc", d(s.crc_errors.into())),
            ("framing", d(s.framing_errors.into())),
            ("rejected", d(s.rejected.into())),
            ("wdt", d(s.watchdog_trips.into())),
        ],
        _ => panic!("message without vector fields: {m:?}"),
    }
}

fn valid_vectors() -> Vec<(&'static str, Frame)> {
    let ch = |duty_limit, current_limit_ma, counts_per_rev| ChannelConfig {
        duty_limit,
        current_limit_ma,
        counts_per_rev,
    };
    let st = |encoder, current_ma| ChannelState {
        encoder,
        current_ma,
    };
    vec![
        ("ping_n1", Frame::new(node(1), 0, Message::Ping)),
        ("enable_n1", Frame::new(node(1), 1, Message::Enable)),
        (
            "enable_bcast",
            Frame::new(Address::BROADCAST, 2, Message::Enable),
        ),
        ("disable_n3", Frame::new(node(3), 3, Message::Disable)),
        (
            "disable_bcast",
            Frame::new(Address::BROADCAST, 4, Message::Disable),
        ),
        (
            "estop_bcast",
            Frame::new(Address::BROADCAST, 5, Message::EStop),
        ),
        ("estop_n2", Frame::new(node(2), 6, Message::EStop)),
        ("get_state_n2", Frame::new(node(2), 7, Message::GetState)),
        ("get_stats_n1", Frame::new(node(1), 8, Message::GetStats)),
        (
            "set_duty_zero",
            Frame::new(node(1), 9, Message::SetDuty { duty: [0, 0] }),
        ),
        (
            "set_duty_half_neg",
            Frame::new(
                node(2),
                10,
                Message::SetDuty {
                    duty: [16384, -16384],
                },
            ),
        ),
        (
            "set_duty_full_scale",
            Frame::new(
                node(3),
                255,
                Message::SetDuty {
                    duty: [32767, -32767],
                },
            ),
        ),
        (
            "set_duty_node254",
            Frame::new(node(254), 128, Message::SetDuty { duty: [-1, 256] }),
        ),
        (
            "sync_duty_3_nodes",
            Frame::new(
                Address::BROADCAST,
                10,
                Message::sync_duty(&[[16384, -16384], [100, -200], [32767, 0]]).unwrap(),
            ),
        ),
        (
            "sync_duty_1_node",
            Frame::new(
                Address::BROADCAST,
                0,
                Message::sync_duty(&[[0, 0]]).unwrap(),
            ),
        ),
        (
            "sync_duty_6_nodes",
            Frame::new(
                Address::BROADCAST,
                255,
                Message::sync_duty(&[[1, -1], [2, -2], [3, -3], [4, -4], [-32767, 32767], [0, 6]])
                    .unwrap(),
            ),
        ),
        (
            "set_current",
            Frame::new(
                node(1),
                11,
                Message::SetCurrent {
                    current_ma: [1500, -2500],
                },
            ),
        ),
        (
            "set_current_extremes",
            Frame::new(
                node(2),
                12,
                Message::SetCurrent {
                    current_ma: [-32767, 32767],
                },
            ),
        ),
        (
            "configure_default",
            Frame::new(node(1), 13, Message::Configure(Config::default())),
        ),
        (
            "configure_limits",
            Frame::new(
                node(2),
                14,
                Message::Configure(Config {
                    watchdog_ms: 20,
                    channels: [ch(24000, 3000, 2000), ch(0, 32767, 4_294_967_295)],
                }),
            ),
        ),
        (
            "configure_wdt_max",
            Frame::new(
                node(3),
                15,
                Message::Configure(Config {
                    watchdog_ms: 10000,
                    channels: [ch(32767, 0, 0), ch(1, 1, 1)],
                }),
            ),
        ),
        (
            "pong_n1",
            Frame::new(
                node(1),
                0,
                Message::Pong(Pong {
                    protocol_version: 2,
                    channels: 2,
                    firmware_version: 0x0200,
                }),
            ),
        ),
        (
            // What a version-1 node answers: a valid frame, refused by a
            // version-2 host on its `protocol` field.
            "pong_v1_node",
            Frame::new(
                node(2),
                3,
                Message::Pong(Pong {
                    protocol_version: 1,
                    channels: 2,
                    firmware_version: 0x0102,
                }),
            ),
        ),
        (
            "pong_n3_one_channel",
            Frame::new(
                node(3),
                0,
                Message::Pong(Pong {
                    protocol_version: 2,
                    channels: 1,
                    firmware_version: 0x0200,
                }),
            ),
        ),
        (
            "state_enabled",
            Frame::new(
                node(1),
                9,
                Message::State(State {
                    timestamp_us: 1_000_000,
                    status: Status(Status::ENABLED),
                    channels: [st(12345, 250), st(-6789, -120)],
                }),
            ),
        ),
        (
            "state_extremes",
            Frame::new(
                node(2),
                10,
                Message::State(State {
                    timestamp_us: u32::MAX,
                    status: Status(Status::ENABLED | Status::DUTY_LIMITED | Status::CURRENT_MODE),
                    channels: [st(i32::MAX, i16::MAX), st(i32::MIN, i16::MIN)],
                }),
            ),
        ),
        (
            "state_fault_watchdog",
            Frame::new(
                node(3),
                255,
                Message::State(State {
                    timestamp_us: 0,
                    status: Status(Status::FAULT | Status::FAULT_WATCHDOG | Status::RX_ERROR),
                    channels: [st(0, 0), st(0, 0)],
                }),
            ),
        ),
        (
            "state_fault_estop_overcurrent",
            Frame::new(
                node(1),
                77,
                Message::State(State {
                    timestamp_us: 65536,
                    status: Status(
                        Status::FAULT
                            | Status::FAULT_ESTOP
                            | Status::FAULT_OVERCURRENT
                            | Status::FAULT_DRIVER
                            | Status::ENCODER_WARN,
                    ),
                    channels: [st(-1, -1), st(256, 0)],
                }),
            ),
        ),
        (
            "ack_enable",
            Frame::new(
                node(1),
                1,
                Message::Ack {
                    request: MsgType::Enable,
                },
            ),
        ),
        (
            "ack_configure",
            Frame::new(
                node(2),
                14,
                Message::Ack {
                    request: MsgType::Configure,
                },
            ),
        ),
        (
            "nack_not_enabled",
            Frame::new(
                node(2),
                10,
                Message::Nack(Nack {
                    request: MsgType::SetDuty.code(),
                    code: NackCode::NotEnabled,
                    arg: 0,
                }),
            ),
        ),
        (
            "nack_fault_latched",
            Frame::new(
                node(3),
                16,
                Message::Nack(Nack {
                    request: MsgType::Enable.code(),
                    code: NackCode::FaultLatched,
                    arg: (Status::FAULT | Status::FAULT_WATCHDOG) as u8,
                }),
            ),
        ),
        (
            "nack_bad_value",
            Frame::new(
                node(1),
                17,
                Message::Nack(Nack {
                    request: MsgType::Configure.code(),
                    code: NackCode::BadValue,
                    arg: 0,
                }),
            ),
        ),
        (
            "nack_bad_length",
            Frame::new(
                node(1),
                18,
                Message::Nack(Nack {
                    request: MsgType::SetDuty.code(),
                    code: NackCode::BadLength,
                    arg: 4,
                }),
            ),
        ),
        (
            "nack_wrong_state",
            Frame::new(
                node(2),
                19,
                Message::Nack(Nack {
                    request: MsgType::Configure.code(),
                    code: NackCode::WrongState,
                    arg: 0,
                }),
            ),
        ),
        (
            "nack_unsupported",
            Frame::new(
                node(3),
                20,
                Message::Nack(Nack {
                    request: 0x42,
                    code: NackCode::Unsupported,
                    arg: 0x42,
                }),
            ),
        ),
        (
            "stats_n1",
            Frame::new(
                node(1),
                8,
                Message::Stats(Stats {
                    rx_frames: 65535,
                    crc_errors: 3,
                    framing_errors: 2,
                    rejected: 1,
                    watchdog_trips: 0,
                }),
            ),
        ),
    ]
}

/// Wire bytes of a raw frame body (header + payload) with a correct CRC.
fn wire_with_crc(body: &[u8]) -> Vec<u8> {
    let mut raw = body.to_vec();
    raw.extend_from_slice(&crc32c(body).to_le_bytes());
    cobs_wire(&raw)
}

fn cobs_wire(raw: &[u8]) -> Vec<u8> {
    let mut out = vec![0u8; anat_protocol::cobs::max_encoded_len(raw.len()) + 1];
    let n = anat_protocol::cobs::encode(raw, &mut out).unwrap();
    out.truncate(n);
    out.push(0);
    out
}

fn encode(f: &Frame) -> Vec<u8> {
    let mut b = [0u8; MAX_WIRE];
    let n = f.encode(&mut b).unwrap();
    b[..n].to_vec()
}

fn corrupt_vectors() -> Vec<(&'static str, ErrorKind, Vec<u8>)> {
    let duty = encode(&Frame::new(
        node(2),
        10,
        Message::SetDuty {
            duty: [16384, -16384],
        },
    ));
    let mut flipped = duty.clone();
    flipped[5] ^= 0x01; // one payload bit
    let mut crc_flip = duty.clone();
    let l = crc_flip.len();
    crc_flip[l - 2] ^= 0x80; // top bit of the CRC's last byte
    let mut addr_flip = duty.clone();
    addr_flip[1] ^= 0x01; // node 2 -> node 3
    let mut cobs_trunc = duty.clone();
    cobs_trunc.remove(l - 3); // drop a byte: last COBS group runs past the end
    let mut overflow = vec![0x55u8; 40];
    overflow.push(0);
    vec![
        ("corrupt_payload_bit", ErrorKind::BadCrc, flipped),
        ("corrupt_crc_bit", ErrorKind::BadCrc, crc_flip),
        ("corrupt_address", ErrorKind::BadCrc, addr_flip),
        ("corrupt_cobs_truncated", ErrorKind::Cobs, cobs_trunc),
        (
            "corrupt_too_short",
            ErrorKind::TooShort,
            cobs_wire(&[0x01, 0x01, 0x00]),
        ),
        ("corrupt_overflow", ErrorKind::Overflow, overflow),
        // Good CRC, bad content:
        (
            "reject_unknown_type",
            ErrorKind::UnknownType,
            wire_with_crc(&[0x01, 0x42, 0x00]),
        ),
        (
            "reject_address_zero",
            ErrorKind::BadAddress,
            wire_with_crc(&[0x00, 0x01, 0x00]),
        ),
        (
            "reject_broadcast_set_duty",
            ErrorKind::BadAddress,
            wire_with_crc(&[0xFF, 0x05, 0x00, 0x00, 0x10, 0x00, 0x10]),
        ),
        (
            "reject_unicast_sync_duty",
            ErrorKind::BadAddress,
            wire_with_crc(&[0x01, 0x0A, 0x00, 0x00, 0x10, 0x00, 0x10]),
        ),
        (
            "reject_sync_duty_odd_length",
            ErrorKind::BadLength,
            wire_with_crc(&[0xFF, 0x0A, 0x00, 0x00, 0x10, 0x00, 0x10, 0x01, 0x00]),
        ),
        (
            "reject_sync_duty_empty",
            ErrorKind::BadLength,
            wire_with_crc(&[0xFF, 0x0A, 0x00]),
        ),
        (
            "reject_sync_duty_duty_min",
            ErrorKind::BadValue,
            wire_with_crc(&[
                0xFF, 0x0A, 0x00, 0x00, 0x10, 0x00, 0x10, 0x00, 0x00, 0x00, 0x80,
            ]),
        ),
        (
            "reject_broadcast_reply",
            ErrorKind::BadAddress,
            wire_with_crc(&[0xFF, 0x83, 0x00, 0x02]),
        ),
        (
            "reject_set_duty_short",
            ErrorKind::BadLength,
            wire_with_crc(&[0x01, 0x05, 0x00, 0x00, 0x10]),
        ),
        (
            "reject_ping_with_payload",
            ErrorKind::BadLength,
            wire_with_crc(&[0x01, 0x01, 0x00, 0x00]),
        ),
        (
            "reject_duty_min",
            ErrorKind::BadValue,
            wire_with_crc(&[0x01, 0x05, 0x00, 0x00, 0x80, 0x00, 0x00]),
        ),
        (
            "reject_watchdog_zero",
            ErrorKind::BadValue,
            wire_with_crc(&[
                0x01, 0x08, 0x00, 0x00, 0x00, 0xFF, 0x7F, 0, 0, 0, 0, 0, 0, 0xFF, 0x7F, 0, 0, 0, 0,
                0, 0,
            ]),
        ),
        (
            "reject_status_reserved",
            ErrorKind::BadValue,
            wire_with_crc(&[
                0x01, 0x82, 0x00, 0, 0, 0, 0, 0x01, 0x04, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0,
            ]),
        ),
        (
            "reject_ack_of_reply",
            ErrorKind::BadValue,
            wire_with_crc(&[0x01, 0x83, 0x00, 0x82]),
        ),
    ]
}

const HEADER: &str = "\
# anat protocol test vectors (protocol version 2). Format: docs/protocol.md, section 9.
# GENERATED by `ANAT_HW_REGEN_VECTORS=1 cargo test -p anat-protocol --test vectors`: do not edit.
#
# Valid frames:   <name> <type> <node> <seq> [<key>=<value> ...] raw=<hex> frame=<hex>
# Invalid frames: <name> INVALID - - error=<kind> frame=<hex>
# raw   = header + payload + CRC-32C (little-endian), before COBS
# frame = exact wire bytes: COBS(raw) followed by the 00 delimiter
# Integers are decimal or 0x-prefixed hex (strtol/strtoul with base 0).
# CRC-32C check value: crc32c(ASCII 123456789) = 0xE3069283.
";

fn generate() -> String {
    let mut s = String::from(HEADER);
    s.push_str("\n# --- valid frames ---\n");
    for (name, f) in valid_vectors() {
        let mut raw = [0u8; MAX_RAW];
        let n = f.encode_raw(&mut raw).unwrap();
        write!(
            s,
            "{name} {} {} {}",
            f.message.msg_type().name(),
            f.address.get(),
            f.seq
        )
        .unwrap();
        for (k, v) in fields(&f.message) {
            write!(s, " {k}={v}").unwrap();
        }
        writeln!(s, " raw={} frame={}", hex(&raw[..n]), hex(&encode(&f))).unwrap();
    }
    s.push_str(
        "\n# --- invalid frames: a fresh receiver drops each one with the given error ---\n",
    );
    for (name, kind, wire) in corrupt_vectors() {
        writeln!(
            s,
            "{name} INVALID - - error={} frame={}",
            kind.name(),
            hex(&wire)
        )
        .unwrap();
    }
    s
}

fn regen() -> bool {
    std::env::var_os("ANAT_HW_REGEN_VECTORS").is_some()
}

#[test]
fn vectors_file_is_current() {
    let want = generate();
    if regen() {
        std::fs::write(path(), &want).unwrap();
    }
    let have = std::fs::read_to_string(path()).unwrap_or_default();
    assert!(
        have == want,
        "tests/data/vectors.txt differs from the encoder's output; regenerate with ANAT_HW_REGEN_VECTORS=1"
    );
}

fn int(v: &str) -> i64 {
    let (neg, body) = v.strip_prefix('-').map_or((false, v), |b| (true, b));
    let x = match body.strip_prefix("0x") {
        Some(h) => i64::from_str_radix(h, 16).unwrap(),
        None => body.parse::<i64>().unwrap(),
    };
    if neg {
        -x
    } else {
        x
    }
}

/// Builds the message a vector line describes from its `key=value` fields
/// (independently of [`fields`], so a formatter bug cannot hide itself).
fn message_from_fields(t: MsgType, kv: &BTreeMap<&str, &str>) -> Message {
    let g = |k: &str| int(kv.get(k).unwrap_or_else(|| panic!("missing field {k}")));
    match t {
        MsgType::Ping => Message::Ping,
        MsgType::Enable => Message::Enable,
        MsgType::Disable => Message::Disable,
        MsgType::EStop => Message::EStop,
        MsgType::GetState => Message::GetState,
        MsgType::GetStats => Message::GetStats,
        MsgType::SetDuty => Message::SetDuty {
            duty: [g("duty0") as i16, g("duty1") as i16],
        },
        MsgType::SetCurrent => Message::SetCurrent {
            current_ma: [g("cur0") as i16, g("cur1") as i16],
        },
        MsgType::SyncDuty => {
            let duty: Vec<[i16; 2]> = (1..=6)
                .take_while(|a| kv.contains_key(format!("node{a}_duty0").as_str()))
                .map(|a| {
                    [
                        g(&format!("node{a}_duty0")) as i16,
                        g(&format!("node{a}_duty1")) as i16,
                    ]
                })
                .collect();
            Message::sync_duty(&duty).unwrap()
        }
        MsgType::Configure => Message::Configure(Config {
            watchdog_ms: g("watchdog_ms") as u16,
            channels: [0, 1].map(|i| ChannelConfig {
                duty_limit: g(&format!("duty_limit{i}")) as u16,
                current_limit_ma: g(&format!("current_limit{i}")) as u16,
                counts_per_rev: g(&format!("cpr{i}")) as u32,
            }),
        }),
        MsgType::Pong => Message::Pong(Pong {
            protocol_version: g("protocol") as u8,
            channels: g("channels") as u8,
            firmware_version: g("fw") as u16,
        }),
        MsgType::State => Message::State(State {
            timestamp_us: g("t_us") as u32,
            status: Status(g("status") as u16),
            channels: [0, 1].map(|i| ChannelState {
                encoder: g(&format!("enc{i}")) as i32,
                current_ma: g(&format!("cur{i}")) as i16,
            }),
        }),
        MsgType::Ack => Message::Ack {
            request: MsgType::from_code(g("request") as u8).unwrap(),
        },
        MsgType::Nack => Message::Nack(Nack {
            request: g("request") as u8,
            code: NackCode::from_code(g("code") as u8).unwrap(),
            arg: g("arg") as u8,
        }),
        MsgType::Stats => Message::Stats(Stats {
            rx_frames: g("rx") as u16,
            crc_errors: g("crc") as u16,
            framing_errors: g("framing") as u16,
            rejected: g("rejected") as u16,
            watchdog_trips: g("wdt") as u16,
        }),
        _ => panic!("type {t:?} has no vector fields"),
    }
}

#[test]
fn vectors_file_roundtrip() {
    // While regenerating, the other test is rewriting the file: check the new text.
    let text = if regen() {
        generate()
    } else {
        std::fs::read_to_string(path()).unwrap()
    };
    let (mut valid, mut invalid) = (0, 0);
    let mut types_seen = std::collections::BTreeSet::new();
    let mut kinds_seen = std::collections::BTreeSet::new();
    for (lineno, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let tok: Vec<&str> = line.split_whitespace().collect();
        assert!(tok.len() >= 5, "line {}: too few fields", lineno + 1);
        let kv: BTreeMap<&str, &str> = tok[4..]
            .iter()
            .map(|t| {
                t.split_once('=')
                    .unwrap_or_else(|| panic!("line {}: {t}", lineno + 1))
            })
            .collect();
        let wire = unhex(kv["frame"]);
        if tok[1] == "INVALID" {
            let kind = ErrorKind::from_name(kv["error"]).unwrap();
            let mut dec = Decoder::new();
            let results: Vec<_> = dec.push(&wire).collect();
            assert_eq!(results.len(), 1, "{}: {results:?}", tok[0]);
            let err = results[0].unwrap_err();
            assert_eq!(err.kind(), kind, "{}: {err}", tok[0]);
            assert_eq!(dec.stats().errors_of(kind), 1);
            assert_eq!(Frame::decode(&wire).unwrap_err().kind(), kind, "{}", tok[0]);
            kinds_seen.insert(kind.name());
            invalid += 1;
            continue;
        }
        let t = MsgType::from_name(tok[1]).unwrap();
        let address = Address::from_byte(int(tok[2]) as u8).unwrap();
        let frame = Frame::new(address, int(tok[3]) as u8, message_from_fields(t, &kv));
        // encode: byte-exact raw and wire bytes
        let mut raw = [0u8; MAX_RAW];
        let n = frame.encode_raw(&mut raw).unwrap();
        assert_eq!(hex(&raw[..n]), kv["raw"], "{}", tok[0]);
        assert_eq!(hex(&encode(&frame)), kv["frame"], "{}", tok[0]);
        assert_eq!(wire.len(), frame.message.wire_len(), "{}", tok[0]);
        if t != MsgType::SyncDuty {
            assert_eq!(wire.len(), t.wire_len(), "{}", tok[0]);
        }
        // decode: one-shot and streaming, byte by byte
        assert_eq!(Frame::decode(&wire), Ok(frame), "{}", tok[0]);
        assert_eq!(Frame::decode_raw(&raw[..n]), Ok(frame), "{}", tok[0]);
        let mut dec = Decoder::new();
        let mut got = vec![];
        for &b in &wire {
            got.extend(dec.push(&[b]));
        }
        assert_eq!(got, vec![Ok(frame)], "{}", tok[0]);
        types_seen.insert(t.name());
        valid += 1;
    }
    assert_eq!(
        types_seen.len(),
        MsgType::ALL.len(),
        "every type has a vector"
    );
    assert_eq!(
        kinds_seen.len(),
        ErrorKind::ALL.len(),
        "every error kind has a vector"
    );
    assert!(
        valid >= 30 && invalid >= 10,
        "{valid} valid, {invalid} invalid"
    );
}

/// The committed vectors against implementations that share no code with
/// this crate: CRC-32C from the `crc` crate (`CRC_32_ISCSI`, the Castagnoli
/// polynomial, reflected, init and xor-out `0xFFFFFFFF`) and COBS from the
/// `cobs` crate. Every valid line: `raw` = header (address, type, seq as
/// on the line) + payload + CRC-32C of what precedes it, little-endian;
/// `frame` = COBS(`raw`) + `00`, and COBS-decodes back to `raw`. Every
/// `BadCrc` line COBS-decodes to a body whose CRC does not match.
#[test]
fn vectors_agree_with_independent_crc_and_cobs() {
    let crc32c = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
    assert_eq!(crc32c.checksum(b"123456789"), 0xE306_9283, "check value");
    assert_eq!(
        crc32c.checksum(b"123456789"),
        anat_protocol::crc::crc32c(b"123456789")
    );
    let text = std::fs::read_to_string(path()).unwrap();
    let (mut valid, mut bad_crc) = (0, 0);
    for line in text.lines().map(str::trim) {
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let tok: Vec<&str> = line.split_whitespace().collect();
        let kv: BTreeMap<&str, &str> = tok[4..].iter().filter_map(|t| t.split_once('=')).collect();
        let wire = unhex(kv["frame"]);
        let (delimiter, encoded) = wire.split_last().unwrap();
        assert_eq!(*delimiter, 0, "{}: ends with the delimiter", tok[0]);
        if tok[1] == "INVALID" {
            if kv["error"] == "BadCrc" {
                let body = cobs::decode_vec(encoded).unwrap();
                let (msg, tail) = body.split_at(body.len() - 4);
                let carried = u32::from_le_bytes(tail.try_into().unwrap());
                assert_ne!(crc32c.checksum(msg), carried, "{}", tok[0]);
                bad_crc += 1;
            }
            continue;
        }
        let raw = unhex(kv["raw"]);
        assert_eq!(i64::from(raw[0]), int(tok[2]), "{}: address", tok[0]);
        assert_eq!(i64::from(raw[2]), int(tok[3]), "{}: seq", tok[0]);
        let (msg, tail) = raw.split_at(raw.len() - 4);
        assert_eq!(
            crc32c.checksum(msg),
            u32::from_le_bytes(tail.try_into().unwrap()),
            "{}: CRC-32C",
            tok[0]
        );
        assert_eq!(cobs::encode_vec(&raw), encoded, "{}: COBS encode", tok[0]);
        assert_eq!(
            cobs::decode_vec(encoded).unwrap(),
            raw,
            "{}: COBS decode",
            tok[0]
        );
        valid += 1;
    }
    assert!(
        valid >= 30 && bad_crc >= 3,
        "{valid} valid, {bad_crc} BadCrc"
    );
}

/// The SyncDuty example of docs/protocol.md §8, byte by byte as written
/// there (the CRC computed by hand with the bit-wise loop of §3 and checked
/// against the `crc` crate; COBS against the `cobs` crate).
#[test]
fn sync_duty_example_of_the_protocol_doc() {
    let raw: [u8; 19] = [
        0xFF, 0x0A, 0x0A, // broadcast, SyncDuty, seq 10
        0x00, 0x40, 0x00, 0xC0, // node 1: +16384, -16384
        0x64, 0x00, 0x38, 0xFF, // node 2: 100, -200
        0xFF, 0x7F, 0x00, 0x00, // node 3: 32767, 0
        0x33, 0x13, 0xED, 0x26, // CRC-32C 0x26ED1333
    ];
    let wire: [u8; 21] = [
        0x04, 0xFF, 0x0A, 0x0A, 0x02, 0x40, 0x03, 0xC0, 0x64, 0x05, 0x38, 0xFF, 0xFF, 0x7F, 0x01,
        0x05, 0x33, 0x13, 0xED, 0x26, 0x00,
    ];
    let crc32c = crc::Crc::<u32>::new(&crc::CRC_32_ISCSI);
    assert_eq!(crc32c.checksum(&raw[..15]), 0x26ED_1333);
    assert_eq!(cobs::encode_vec(&raw), wire[..20]);
    let f = Frame::new(
        Address::BROADCAST,
        10,
        Message::sync_duty(&[[16384, -16384], [100, -200], [32767, 0]]).unwrap(),
    );
    let mut buf = [0u8; MAX_RAW];
    let n = f.encode_raw(&mut buf).unwrap();
    assert_eq!(buf[..n], raw);
    assert_eq!(encode(&f), wire);
    assert_eq!(Frame::decode(&wire), Ok(f));
    // The budget of §7: 21 bytes for 3 nodes, 4 more per node.
    assert_eq!(f.wire_len(), 21);
}
