//! Codec timing and the per-cycle byte budget.
//!
//! `cargo bench -p anat-hw --bench protocol`

use anat_hw::frame::MAX_WIRE;
use anat_hw::{Address, ChannelState, Decoder, Frame, Message, State, Status};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use std::hint::black_box;

/// Joints per node in the 5-joint, 3-node ANAT setup.
const NODES: [u8; 3] = [2, 2, 1];
/// The byte budget per 1 kHz cycle and direction (DESIGN.md §5).
const BUDGET: usize = 100;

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

fn budget() {
    let down = wire(&commands(1)).len();
    let up = wire(&replies(1)).len();
    let joints: u8 = NODES.iter().sum();
    println!(
        "1 kHz cycle, {joints} joints on {} nodes: host->nodes {down} B ({:.0} us), \
         nodes->host {up} B ({:.0} us); budget {BUDGET} B each way at 1 Mbaud",
        NODES.len(),
        down as f64 * 10.0,
        up as f64 * 10.0
    );
    assert_eq!(down, 39);
    assert_eq!(up, 81);
    // With the leading 0x00 per burst (host) and per reply (nodes):
    let (down_lead, up_lead) = (down + 1, up + NODES.len());
    println!("with leading delimiters: {down_lead} B down, {up_lead} B up");
    assert!(down_lead <= BUDGET && up_lead <= BUDGET);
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

criterion_group!(benches, bench);
criterion_main!(benches);
