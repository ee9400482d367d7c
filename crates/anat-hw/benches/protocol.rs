//! Codec timing, the per-cycle byte budget, and one control cycle's
//! exchange through a pseudo-terminal to the MCU emulator.
//!
//! `cargo bench -p anat-hw --bench protocol`

use anat_hw::frame::MAX_WIRE;
use anat_hw::message::PROTOCOL_VERSION;
use anat_hw::protocol::line;
use anat_hw::{Address, ChannelState, Decoder, Frame, Message, State, Status};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

/// Joints per node in the 5-joint, 3-node ANAT setup.
const NODES: [u8; 3] = [2, 2, 1];

fn node(i: usize) -> Address {
    Address::node(i as u8 + 1).unwrap_or(Address::BROADCAST)
}

fn commands(seq: u8) -> Vec<Frame> {
    (0..NODES.len())
        .map(|i| {
            Frame::new(
                node(i),
                seq,
                Message::SetDuty {
                    duty: [12000, if NODES[i] == 2 { -8000 } else { 0 }],
                },
            )
        })
        .collect()
}

fn replies(seq: u8) -> Vec<Frame> {
    (0..NODES.len())
        .map(|i| {
            Frame::new(
                node(i),
                seq,
                Message::State(State {
                    timestamp_us: 123_456_789,
                    status: Status(Status::ENABLED),
                    channels: [
                        ChannelState {
                            encoder: 1_234_567,
                            current_ma: 850,
                        },
                        ChannelState {
                            encoder: -7_654_321,
                            current_ma: -420,
                        },
                    ],
                }),
            )
        })
        .collect()
}

fn wire(frames: &[Frame]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut buf = [0u8; MAX_WIRE];
    for f in frames {
        if let Ok(n) = f.encode(&mut buf) {
            out.extend_from_slice(&buf[..n]);
        }
    }
    out
}

/// The version-2 group exchange of one 1 kHz cycle against the line's
/// budget (docs/protocol.md §7): bytes from the frames the codec encodes,
/// time from the slot schedule of `anat_protocol::line`.
fn budget() {
    let joints: u8 = NODES.iter().sum();
    let n = NODES.len();
    let duty: Vec<[i16; 2]> = NODES
        .iter()
        .map(|&c| [12000, if c == 2 { -8000 } else { 0 }])
        .collect();
    let sync = Frame::new(
        Address::BROADCAST,
        1,
        Message::sync_duty(&duty).unwrap_or(Message::Ping),
    );
    // The command behind the host's leading 0x00; each State behind its node's.
    let down = 1 + wire(&[sync]).len();
    let up = wire(&replies(1)).len() + n;
    let per_ms = line::BYTES_PER_MS as usize;
    let exchange = line::group_exchange_bytes(sync.wire_len() as u64, n as u64);
    let byte_us = line::BYTE_TIME_NS as f64 / 1e3;
    println!(
        "protocol v{PROTOCOL_VERSION}, 1 kHz cycle, {joints} joints on {n} nodes, {} baud \
         ({byte_us} us a byte, budget {per_ms} B per ms each way):",
        line::BAUD
    );
    println!(
        "  host->nodes: 1 SyncDuty, {down} B ({:.0} % of the budget, {:.0} us)",
        100.0 * down as f64 / per_ms as f64,
        down as f64 * byte_us
    );
    println!(
        "  nodes->host: {n} State in slots, {up} B ({:.0} % of the budget, {:.0} us)",
        100.0 * up as f64 / per_ms as f64,
        up as f64 * byte_us
    );
    println!(
        "  exchange: command, {} B turnaround, {n} slots of {} B: {exchange} byte times = {:.0} us \
         of the 1000 us period ({:.0} us left to the host)",
        line::TURNAROUND_BYTES,
        line::SLOT_BYTES,
        exchange as f64 * byte_us,
        1000.0 - exchange as f64 * byte_us
    );
    // Version 1 for comparison: one SetDuty and one State per node.
    let v1_down = 1 + wire(&commands(1)).len();
    println!(
        "  (version 1: {v1_down} B down, {up} B up, at 1 Mbaud: {} and {} us, \
         not a 1 kHz cycle on one shared return line)",
        v1_down * 10,
        up * 10
    );
    assert_eq!(down, 22);
    assert_eq!(up, 84);
    assert_eq!(exchange, 178);
    assert!(down <= per_ms && up <= per_ms && (exchange as usize) < per_ms);
}

fn bench(c: &mut Criterion) {
    budget();
    let cmd = commands(7)[0];
    let state = replies(7)[0];
    let mut buf = [0u8; MAX_WIRE];

    let mut g = c.benchmark_group("encode");
    g.throughput(Throughput::Elements(1));
    g.bench_function("SetDuty", |b| {
        b.iter(|| black_box(black_box(&cmd).encode(&mut buf)))
    });
    g.bench_function("State", |b| {
        b.iter(|| black_box(black_box(&state).encode(&mut buf)))
    });
    g.finish();

    let cmd_wire = wire(&[cmd]);
    let state_wire = wire(&[state]);
    let mut g = c.benchmark_group("decode");
    g.throughput(Throughput::Elements(1));
    g.bench_function("SetDuty", |b| {
        b.iter(|| black_box(Frame::decode(black_box(&cmd_wire))))
    });
    g.bench_function("State", |b| {
        b.iter(|| black_box(Frame::decode(black_box(&state_wire))))
    });
    let mut dec = Decoder::new();
    g.bench_function("State streaming", |b| {
        b.iter(|| {
            for r in dec.push(black_box(&state_wire)) {
                let _ = black_box(r);
            }
        })
    });
    g.finish();

    let cycle_up = wire(&replies(9));
    let mut g = c.benchmark_group("cycle");
    g.throughput(Throughput::Elements(3));
    g.bench_function("encode 3 SetDuty", |b| {
        let frames = commands(9);
        b.iter(|| {
            for f in &frames {
                let _ = black_box(f.encode(&mut buf));
            }
        })
    });
    g.bench_function("decode 3 State (streaming)", |b| {
        b.iter(|| {
            for r in dec.push(black_box(&cycle_up)) {
                let _ = black_box(r);
            }
        })
    });
    g.finish();
}

/// One control cycle's exchange through a real pseudo-terminal: the host
/// writes `0x00` + one SyncDuty (protocol version 2's group exchange), the emulator (lock-step, so each
/// round also integrates one plant period, ≈ 55 µs) answers 3 State, the host
/// reads them all. serialport on both ends, as in `anat run` / `anat mcu-sim`.
fn pty_loop(c: &mut Criterion) {
    use anat_core::experiment::anat_rest;
    use anat_core::{Model, SimConfig};
    use anat_hw::drive::{anat_drives, channel_layout};
    use anat_hw::emulator::{Clock, Emulator, EmulatorConfig};
    use anat_hw::transport::{Link, SerialTransport, Transport, BAUD};
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    use std::time::Duration;

    let Ok((master, slave)) = serialport::TTYPort::pair() else {
        eprintln!("no pseudo-terminal: pty bench skipped");
        return;
    };
    let Some(path) = serialport::SerialPort::name(&slave) else {
        return;
    };
    let Some(layout) = channel_layout(5, 3) else {
        return;
    };
    let cfg = EmulatorConfig::new(layout, Clock::LockStep);
    let Ok(mut emu) = Emulator::new(
        &Model::anat(),
        SimConfig::realistic(),
        anat_rest(),
        anat_drives(),
        cfg,
    ) else {
        return;
    };
    let stop = Arc::new(AtomicBool::new(false));
    let s = Arc::clone(&stop);
    let node = std::thread::spawn(move || {
        let mut port = SerialTransport::from_port(Box::new(master));
        let _ = emu.run(&mut port, &s, |_| {});
    });
    let Ok(host) = SerialTransport::open(&path, BAUD) else {
        return;
    };
    let mut link = Link::new(host);
    let enable = Frame::new(Address::BROADCAST, 0, Message::Enable);
    let _ = link.send(&enable);
    let mut seq = 0u8;
    let mut buf = [0u8; 1 + 3 * MAX_WIRE];
    let mut g = c.benchmark_group("loop");
    g.throughput(Throughput::Elements(1));
    g.bench_function(
        "pty cycle: 1 SyncDuty -> 3 State (lock-step emulator)",
        |b| {
            b.iter(|| {
                let mut n = 1;
                buf[0] = 0;
                let duty = [[12000, -8000], [12000, -8000], [12000, 0]];
                if let Some(m) = Message::sync_duty(&duty) {
                    if let Ok(k) = Frame::new(Address::BROADCAST, seq, m).encode(&mut buf[n..]) {
                        n += k;
                    }
                }
                seq = seq.wrapping_add(1);
                let _ = link.transport_mut().write_all(&buf[..n]);
                let mut got = 0;
                while got < 3 {
                    match link.recv(Duration::from_millis(100)) {
                        Ok(Some(_)) => got += 1,
                        _ => break,
                    }
                }
                black_box(got)
            })
        },
    );
    g.finish();
    stop.store(true, Ordering::Relaxed);
    let _ = node.join();
    drop(slave);
}

criterion_group!(benches, bench, pty_loop);
criterion_main!(benches);
