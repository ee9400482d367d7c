//! Transports: the in-memory duplex link (with fault injection) and the real
//! serial-port path through a pseudo-terminal pair.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

#[path = "../../anat-protocol/tests/common/mod.rs"]
mod common;

use anat_hw::transport::{
    memory_link, FaultConfig, Link, MemoryPort, SerialTransport, Transport, TransportError, BAUD,
};
use anat_hw::{Frame, Message, State, Status};
use rand::rngs::SmallRng;
use rand::SeedableRng;
use std::thread;
use std::time::Duration;

const T: Duration = Duration::from_millis(500);

/// A node stand-in: answers each good unicast frame with a State reply that
/// echoes its address and seq; a broadcast EStop ends it. Returns the number
/// of frames answered and the decoder's error count.
fn echo_node<P>(port: P) -> thread::JoinHandle<(usize, u64)>
where
    P: Transport + Send + 'static,
    P::Error: Send,
{
    thread::spawn(move || {
        let mut link = Link::new(port);
        let mut answered = 0;
        loop {
            match link.recv(Duration::from_secs(5)) {
                Ok(Some(f)) if f.address.is_broadcast() => break,
                Ok(Some(f)) => {
                    let reply = Frame::new(
                        f.address,
                        f.seq,
                        Message::State(State {
                            timestamp_us: answered as u32,
                            status: Status(Status::ENABLED),
                            ..State::default()
                        }),
                    );
                    link.send(&reply).unwrap();
                    answered += 1;
                }
                Ok(None) => panic!("node: no frame for 5 s after {answered}"),
                Err(e) => panic!("node: {e}"),
            }
        }
        (answered, link.decoder().stats().errors())
    })
}

/// Tells an [`echo_node`] to stop.
fn stop<P: Transport>(host: &mut Link<P>) {
    host.send(&Frame::new(anat_hw::Address::BROADCAST, 0, Message::EStop))
        .unwrap();
}

fn unicast_frames(seed: u64, n: usize) -> Vec<Frame> {
    let mut rng = SmallRng::seed_from_u64(seed);
    (0..n)
        .map(|i| {
            let mut f = common::random_frame_of(&mut rng, anat_hw::MsgType::SetDuty);
            f.seq = i as u8;
            f
        })
        .collect()
}

fn exchange<P: Transport>(host: &mut Link<P>, frames: &[Frame]) {
    for f in frames {
        host.send(f)
            .unwrap_or_else(|e| panic!("send {}: {e}", f.seq));
        let reply = host
            .recv(T)
            .unwrap_or_else(|e| panic!("recv {}: {e}", f.seq))
            .expect("reply within timeout");
        assert_eq!((reply.address, reply.seq), (f.address, f.seq));
        assert!(matches!(reply.message, Message::State(_)));
    }
}

#[test]
fn memory_link_request_reply() {
    let (host, node) = memory_link();
    let frames = unicast_frames(1, 200);
    let h = echo_node(node);
    let mut host = Link::new(host);
    exchange(&mut host, &frames);
    stop(&mut host);
    assert_eq!(h.join().unwrap(), (200, 0));
    assert_eq!(host.decoder().stats().errors(), 0);
}

#[test]
fn memory_link_timeout_and_disconnect() {
    let (mut a, b) = memory_link();
    let mut buf = [0u8; 4];
    assert_eq!(a.read(&mut buf, Duration::from_millis(5)).unwrap(), 0);
    drop(b);
    assert!(matches!(
        a.read(&mut buf, Duration::from_millis(5)),
        Err(TransportError::Disconnected)
    ));
    assert!(matches!(
        a.write_all(&[1]),
        Err(TransportError::Disconnected)
    ));
}

#[test]
fn memory_link_fault_injection() {
    let (mut host, mut node): (MemoryPort, MemoryPort) = memory_link();
    host.set_faults(FaultConfig {
        corrupt: 0.02,
        drop_byte: 0.01,
        drop_write: 0.0,
        seed: 42,
    });
    let frames = unicast_frames(2, 5000);
    let mut wire = Vec::new();
    for f in &frames {
        wire.clear();
        wire.push(0);
        common::push_wire(&mut wire, f);
        host.write_all(&wire).unwrap();
    }
    let fs = *host.fault_stats();
    assert!(fs.corrupted > 0 && fs.dropped > 0);
    // Same seed, same faults.
    let (mut h2, _n2) = memory_link();
    h2.set_faults(FaultConfig {
        corrupt: 0.02,
        drop_byte: 0.01,
        drop_write: 0.0,
        seed: 42,
    });
    for f in &frames {
        wire.clear();
        wire.push(0);
        common::push_wire(&mut wire, f);
        h2.write_all(&wire).unwrap();
    }
    assert_eq!(*h2.fault_stats(), fs);

    let mut link = Link::new(&mut node);
    let mut got = Vec::new();
    while let Some(f) = link.recv(Duration::from_millis(20)).unwrap() {
        got.push(f);
    }
    // Every received frame is a sent one, in order; lost ones are counted.
    let mut j = 0;
    for g in &got {
        let k = frames[j..]
            .iter()
            .position(|f| f == g)
            .expect("no corrupt frame accepted");
        j += k + 1;
    }
    let errors = link.decoder().stats().errors();
    assert!(got.len() < frames.len() && errors > 0);
    assert!(got.len() as u64 + errors >= frames.len() as u64 - 5);
}

#[test]
fn memory_link_dropped_writes() {
    let (mut host, mut node) = memory_link();
    host.set_faults(FaultConfig {
        drop_write: 0.5,
        seed: 7,
        ..FaultConfig::NONE
    });
    let frames = unicast_frames(3, 400);
    let mut link = Link::new(&mut host);
    for f in &frames {
        link.send(f).unwrap();
    }
    let dropped = link.transport_mut().fault_stats().writes_dropped;
    assert!(dropped > 100 && dropped < 300, "{dropped}");
    let mut rx = Link::new(&mut node);
    let mut n = 0;
    while rx.recv(Duration::from_millis(20)).unwrap().is_some() {
        n += 1;
    }
    assert_eq!(n as u64, 400 - dropped);
    assert_eq!(rx.decoder().stats().errors(), 0);
}

/// The real serial code path: `serialport::TTYPort::pair()` gives a
/// pseudo-terminal whose slave opens by path exactly like a USB adapter.
#[test]
fn pty_serial_port_echo() {
    let (master, slave) = serialport::TTYPort::pair().expect("pty pair");
    let path = serialport::SerialPort::name(&slave).expect("slave path");
    let host = SerialTransport::open(&path, BAUD).expect("open slave by path");
    let frames = unicast_frames(4, 300);
    let node = echo_node(SerialTransport::from_port(Box::new(master)));
    let mut host = Link::new(host);
    exchange(&mut host, &frames);
    stop(&mut host);
    assert_eq!(node.join().unwrap(), (300, 0));
    assert_eq!(host.decoder().stats().errors(), 0);
    drop(slave);
}

/// On real hardware: `ANAT_HW_PORT=/dev/ttyUSB0 [ANAT_HW_NODE=1] cargo test -p
/// anat-hw --test transport -- --ignored real_node_ping`. Pings a node and
/// reads its state and counters.
#[test]
#[ignore = "needs a motor node: set ANAT_HW_PORT (and optionally ANAT_HW_NODE)"]
fn real_node_ping() {
    let path = std::env::var("ANAT_HW_PORT").expect("set ANAT_HW_PORT to the node's serial port");
    let id: u8 = std::env::var("ANAT_HW_NODE").map_or(1, |s| s.parse().expect("ANAT_HW_NODE"));
    let node = anat_hw::Address::node(id).expect("node address 1..=254");
    let mut link = Link::new(SerialTransport::open(&path, BAUD).expect("open port"));
    // Give an auto-reset board time to boot, then flush its garbage.
    thread::sleep(Duration::from_millis(1500));
    link.transport_mut().write_all(&[0]).unwrap();
    for (seq, msg) in [
        (1u8, Message::Ping),
        (2, Message::GetState),
        (3, Message::GetStats),
    ] {
        link.send(&Frame::new(node, seq, msg)).unwrap();
        let reply = link.recv(T).unwrap().expect("node answers within 500 ms");
        assert_eq!((reply.address, reply.seq), (node, seq));
        eprintln!("{reply:?}");
    }
    // One reply per request, nothing more.
    assert_eq!(link.recv(Duration::from_millis(20)).unwrap(), None);
}
