//! The MCU emulator: the ATmega16 motor nodes of `docs/protocol.md` on one
//! serial line (a bus: every node sees every byte, each answers only its own
//! address), driving the simulated ANAT plant of `anat-core` through the DC
//! motor model.
//!
//! Per node: the Disabled / Enabled / Fault state machine, Configure, the
//! watchdog (no applied set-point or Enable within `watchdog_ms` → PWM off,
//! `FAULT_WATCHDOG` latched), EStop, the over-current trip, the error
//! counters of `GetStats`, and the `State` reply (encoder counts, current,
//! status, timestamp) sampled when the request's delimiter arrives, before the
//! new set-point is applied.
//!
//! Per channel: the duty (clamped to `duty_limit`) drives the joint's
//! bridge in the [`Plant`] (DC motor model → torque at the true joint speed →
//! rigid body); with the bridge off (Disabled, Fault) the motor coasts: no
//! current, no torque, and a joint with a holding brake ([`Drive::brake`]) is
//! held still. The quadrature count is
//! `floor(q · cpr · N / 2π)` of the true position, with `cpr` from Configure
//! (the drive's own value until a Configure with a non-zero `cpr` arrives);
//! emulated encoders never miscount, so `ENCODER_WARN` never shows.
//! `SetCurrent` is answered Nack Unsupported, like the firmware (no current loop).
//!
//! Time: node clocks (`State::timestamp_us`) and the plant follow a [`Clock`]:
//! * [`Clock::RealTime`]: the plant advances one control period per period of
//!   wall-clock time, with the duties applied at that moment (zero-order hold);
//!   behind schedule it integrates one period per pass and serves the line
//!   between passes; more than [`MAX_CATCH_UP`] periods behind it skips ahead
//!   (the plant loses that time; counted in [`Emulator::overruns`]).
//!   Timestamps are the plant time (+ skipped time), i.e. the wall clock
//!   since start to within a period, sampled at the last integrated period.
//!   In [`Emulator::run`] the plant is integrated on a thread of its own and
//!   the serve loop (the nodes) only posts each period's bridges to it: the
//!   nodes answer at once whatever the integration costs, as a real node
//!   does while the physics runs on, and a plant thread that the operating
//!   system holds back delays the plant, not the replies (the nodes then
//!   sample the last integrated period; [`Emulator::plant_lag`]). One
//!   thread doing both was starved for 40 ms and more by a machine whose
//!   cores were busy, its replies with it.
//! * [`Clock::LockStep`]: the plant advances one period when every node has
//!   received a set-point (SetDuty/SetCurrent) since the last advance, or when
//!   a node receives its second one (a lost command does not stall the plant);
//!   timestamps are plant time. Runs are then independent of scheduling: the
//!   host can run as fast as the link goes, and a seeded run is reproducible.
//!
//! The watchdog and the over-current timer always run on wall-clock time. A
//! watchdog is checked before the bytes just read are served (a command after
//! the timeout is too late), except when the emulator itself woke more than
//! 1 ms late: then the bytes may have arrived in time during its stall (a real
//! node is never preempted), and they are served first.

use crate::cobs;
use crate::drive::Drive;
use crate::error::ErrorKind;
use crate::frame::{Address, Frame, MAX_ENCODED, MAX_RAW, MAX_WIRE};
use crate::message::{Message, MsgType, CHANNELS};
use crate::plant::Plant;
use anat_core::{Model, SimConfig, Simulator};
use nalgebra::SVector;
use std::fmt;
use std::time::Duration;
use std::vec::Vec;

mod clock;
mod node;

pub use clock::{Clock, MAX_CATCH_UP};
pub use node::{Event, EventKind, Handled, Node, NodeMode, Sample, EMULATOR_FIRMWARE};

/// One applied SetDuty, for the record ([`EmulatorConfig::record`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AppliedDuty {
    /// Node address.
    pub node: u8,
    /// The command's sequence number.
    pub seq: u8,
    /// The duty as applied (after the duty limit).
    pub duty: [i16; CHANNELS],
    /// Plant steps done when it was applied.
    pub step: u64,
}

/// What the emulator recorded ([`EmulatorConfig::record`]).
#[derive(Debug, Clone, Default)]
pub struct EmulatorLog<const N: usize> {
    /// Every applied SetDuty, in order.
    pub applied: Vec<AppliedDuty>,
    /// True plant positions: index 0 the initial state, index k after k steps.
    pub plant_q: Vec<SVector<f64, N>>,
}

/// A node that stops answering: its transmit line dies after it received
/// `after_setpoints` set-points (it still receives and acts).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mute {
    /// Node address.
    pub node: u8,
    /// Set-points answered before the line dies.
    pub after_setpoints: u64,
}

/// Emulator settings.
#[derive(Debug, Clone, PartialEq)]
pub struct EmulatorConfig {
    /// Populated channels of each node; node `k` (from 0) has address `k + 1`,
    /// channels are assigned to joints in order (see [`crate::drive::channel_layout`]).
    pub channels: Vec<u8>,
    /// How plant time advances.
    pub clock: Clock,
    /// Emulated time per byte on the wire (10 µs at 1 Mbaud); `None` = instant.
    pub byte_time: Option<Duration>,
    /// Addresses of nodes that are absent (never answer, never act).
    pub absent: Vec<u8>,
    /// A node whose replies stop mid-run.
    pub mute: Option<Mute>,
    /// Keep an [`EmulatorLog`].
    pub record: bool,
    /// Protocol version the nodes report in their Pong
    /// ([`PROTOCOL_VERSION`](crate::message::PROTOCOL_VERSION); 1 emulates nodes of the
    /// first version, which a host of this version refuses).
    pub protocol_version: u8,
}

impl EmulatorConfig {
    /// Nodes with the given channel counts, real time, no byte timing, no log.
    pub fn new(channels: Vec<u8>, clock: Clock) -> EmulatorConfig {
        EmulatorConfig {
            channels,
            clock,
            byte_time: None,
            absent: Vec::new(),
            mute: None,
            record: false,
            protocol_version: crate::message::PROTOCOL_VERSION,
        }
    }

    /// Time per byte at `baud` (8N1: 10 bit times).
    pub fn byte_time_at(baud: u32) -> Duration {
        Duration::from_nanos(10_000_000_000 / u64::from(baud.max(1)))
    }
}

/// Errors of the emulator.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EmulatorError<E> {
    /// The nodes' channels do not drive the model's joints one to one.
    #[error(
        "emulator configuration: nodes with {channels:?} channels do not drive exactly {joints} \
         joints (1 or 2 channels per node)"
    )]
    ChannelLayout {
        /// Channels per node, as given.
        channels: Vec<u8>,
        /// Joints of the model.
        joints: usize,
    },
    /// More nodes than addresses.
    #[error("emulator configuration: {nodes} nodes, at most 254 addresses")]
    TooManyNodes {
        /// Nodes given.
        nodes: usize,
    },
    /// The plant could not be built or diverged.
    #[error("emulated plant: {0}")]
    Plant(#[source] anat_core::Error),
    /// The transport failed.
    #[error("emulator link: {0}")]
    Transport(#[source] E),
}

pub(super) struct Channel {
    pub(super) node: usize,
    pub(super) channel: usize,
}

/// The emulated nodes and the plant they drive (module docs).
pub struct Emulator<const N: usize> {
    pub(super) cfg: EmulatorConfig,
    pub(super) plant: Plant<N>,
    pub(super) nodes: Vec<Node>,
    pub(super) present: Vec<bool>,
    /// Per joint: its node and channel.
    pub(super) joints: [Channel; N],
    /// Per node and channel: its joint.
    pub(super) joint_of: Vec<[Option<usize>; CHANNELS]>,
    pub(super) rx: [u8; MAX_ENCODED],
    pub(super) rx_len: usize,
    pub(super) rx_overflow: bool,
    pub(super) tx: Vec<u8>,
    pub(super) seen: Vec<bool>,
    pub(super) setpoints: Vec<u64>,
    pub(super) over: Vec<[bool; CHANNELS]>,
    pub(super) steps: u64,
    /// The plant's positions and velocities as of its last integrated
    /// period: what the nodes sample (in [`Emulator::run`]'s real time the
    /// plant is integrated on another thread).
    pub(super) q_now: SVector<f64, N>,
    pub(super) v_now: SVector<f64, N>,
    /// Most periods the plant thread was behind the line (real time).
    pub(super) plant_lag: u64,
    pub(super) period_us: u64,
    pub(super) overruns: u64,
    pub(super) skipped: u64,
    pub(super) events: Vec<Event>,
    pub(super) log: EmulatorLog<N>,
    pub(super) failed: Option<anat_core::Error>,
}

impl<const N: usize> fmt::Debug for Emulator<N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Emulator")
            .field("nodes", &self.nodes)
            .field("steps", &self.steps)
            .finish_non_exhaustive()
    }
}

impl<const N: usize> Emulator<N> {
    /// Nodes per `cfg` driving a plant built from `model` with `sim`
    /// (`sim.control_dt` is the plant period), at rest at `q0`.
    pub fn new(
        model: &Model<N>,
        sim: SimConfig,
        q0: SVector<f64, N>,
        drives: [Drive; N],
        cfg: EmulatorConfig,
    ) -> Result<Emulator<N>, EmulatorError<std::convert::Infallible>> {
        let total: usize = cfg.channels.iter().map(|&c| usize::from(c)).sum();
        if total != N || cfg.channels.iter().any(|&c| c == 0 || c > 2) {
            return Err(EmulatorError::ChannelLayout {
                channels: cfg.channels.clone(),
                joints: N,
            });
        }
        if cfg.channels.len() > 254 {
            return Err(EmulatorError::TooManyNodes {
                nodes: cfg.channels.len(),
            });
        }
        let plant = Plant::new(model, sim, q0, drives).map_err(EmulatorError::Plant)?;
        let period_us = (plant.period() * 1e6).round().max(1.0) as u64;
        let mut nodes = Vec::new();
        let mut joint_of = Vec::new();
        let mut joints: [Channel; N] = core::array::from_fn(|_| Channel {
            node: 0,
            channel: 0,
        });
        let mut j = 0;
        for (k, &c) in cfg.channels.iter().enumerate() {
            let addr = u8::try_from(k + 1).ok().and_then(Address::node).ok_or(
                EmulatorError::TooManyNodes {
                    nodes: cfg.channels.len(),
                },
            )?;
            nodes.push(Node::new(addr, c).with_protocol_version(cfg.protocol_version));
            let mut map = [None; CHANNELS];
            for (ch, slot) in map.iter_mut().enumerate().take(usize::from(c)) {
                *slot = Some(j);
                if let Some(jc) = joints.get_mut(j) {
                    *jc = Channel {
                        node: k,
                        channel: ch,
                    };
                }
                j += 1;
            }
            joint_of.push(map);
        }
        let present = nodes
            .iter()
            .map(|n| !cfg.absent.contains(&n.address().get()))
            .collect();
        let n = nodes.len();
        let mut log = EmulatorLog::default();
        if cfg.record {
            log.plant_q.push(*plant.q());
        }
        let (q_now, v_now) = (*plant.q(), *plant.v());
        Ok(Emulator {
            q_now,
            v_now,
            plant_lag: 0,
            plant,
            nodes,
            present,
            joints,
            joint_of,
            rx: [0; MAX_ENCODED],
            rx_len: 0,
            rx_overflow: false,
            tx: Vec::with_capacity(4 * MAX_WIRE),
            seen: vec![false; n],
            setpoints: vec![0; n],
            over: vec![[false; CHANNELS]; n],
            steps: 0,
            period_us,
            overruns: 0,
            skipped: 0,
            events: Vec::new(),
            log,
            failed: None,
            cfg,
        })
    }

    /// How plant time advances.
    pub fn clock(&self) -> Clock {
        self.cfg.clock
    }

    /// The nodes.
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// The plant's rigid-body simulator.
    pub fn simulator(&self) -> &Simulator<N> {
        self.plant.simulator()
    }

    /// The plant (drives, motors, rigid body).
    pub fn plant(&self) -> &Plant<N> {
        &self.plant
    }

    /// Plant periods integrated.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// Times a real-time emulator fell more than [`MAX_CATCH_UP`] periods behind.
    pub fn overruns(&self) -> u64 {
        self.overruns
    }

    /// Most periods the plant's thread was behind the serve loop in a
    /// real-time [`Emulator::run`] (the nodes answered meanwhile with the
    /// state of the last integrated period).
    pub fn plant_lag(&self) -> u64 {
        self.plant_lag
    }

    /// The record ([`EmulatorConfig::record`]).
    pub fn log(&self) -> &EmulatorLog<N> {
        &self.log
    }

    /// Takes the events since the last call.
    pub fn take_events(&mut self) -> Vec<Event> {
        std::mem::take(&mut self.events)
    }

    /// Takes the bytes the nodes want to send.
    pub fn take_tx(&mut self) -> Vec<u8> {
        std::mem::replace(&mut self.tx, Vec::with_capacity(4 * MAX_WIRE))
    }

    /// The plant error that stopped the emulator, if any.
    pub fn plant_error(&self) -> Option<&anat_core::Error> {
        self.failed.as_ref()
    }

    /// Feeds received bytes at wall time `now_us` (µs since start); replies
    /// accumulate for [`Emulator::take_tx`].
    pub fn receive(&mut self, bytes: &[u8], now_us: u64) {
        for &b in bytes {
            if b != 0 {
                if let Some(slot) = self.rx.get_mut(self.rx_len) {
                    *slot = b;
                    self.rx_len += 1;
                } else {
                    self.rx_overflow = true;
                }
                continue;
            }
            if self.rx_overflow {
                self.bad_on_bus(ErrorKind::Overflow);
            } else if self.rx_len > 0 {
                let mut cand = [0u8; MAX_ENCODED];
                let len = self.rx_len;
                cand[..len].copy_from_slice(&self.rx[..len]);
                self.candidate(&cand[..len], now_us);
            }
            self.rx_len = 0;
            self.rx_overflow = false;
        }
    }

    pub(super) fn bad_on_bus(&mut self, kind: ErrorKind) {
        for (n, p) in self.nodes.iter_mut().zip(&self.present) {
            if *p {
                n.bad_frame(kind);
            }
        }
    }

    pub(super) fn candidate(&mut self, enc: &[u8], now_us: u64) {
        match Frame::decode(enc) {
            Ok(f) => self.frame(&f, now_us),
            Err(e) => match e.kind() {
                ErrorKind::Overflow | ErrorKind::Cobs | ErrorKind::TooShort | ErrorKind::BadCrc => {
                    self.bad_on_bus(e.kind())
                }
                _ => {
                    // Good CRC: the header can be trusted.
                    let mut raw = [0u8; MAX_RAW];
                    let Ok(n) = cobs::decode(enc, &mut raw) else {
                        return;
                    };
                    let (addr, code, seq) = match raw.get(..n) {
                        Some([a, t, s, ..]) => (*a, *t, *s),
                        _ => return,
                    };
                    for k in 0..self.nodes.len() {
                        let me = self.nodes[k].address().get();
                        if !self.present[k] || !(addr == me || addr == 0 || addr == 0xFF) {
                            continue;
                        }
                        let reply = self.nodes[k].reject(code, &e);
                        if addr == me {
                            if let Some(m) = reply {
                                self.send(k, seq, m);
                            }
                        }
                    }
                }
            },
        }
    }

    pub(super) fn send(&mut self, node: usize, seq: u8, message: Message) {
        if let Some(m) = self.cfg.mute {
            if self.nodes[node].address().get() == m.node
                && self.setpoints[node] > m.after_setpoints
            {
                return;
            }
        }
        let frame = Frame::new(self.nodes[node].address(), seq, message);
        let mut buf = [0u8; MAX_WIRE];
        if let Ok(n) = frame.encode(&mut buf) {
            self.tx.push(0);
            self.tx.extend_from_slice(&buf[..n]);
        }
    }

    pub(super) fn frame(&mut self, f: &Frame, now_us: u64) {
        let t = f.message.msg_type();
        let setpoint = matches!(
            t,
            MsgType::SetDuty | MsgType::SetCurrent | MsgType::SyncDuty
        );
        for k in 0..self.nodes.len() {
            if !self.present[k] {
                continue;
            }
            let me = self.nodes[k].address();
            if f.address != me && !f.address.is_broadcast() {
                continue;
            }
            if setpoint && self.cfg.clock == Clock::LockStep && self.seen[k] {
                self.advance(now_us);
                self.seen.iter_mut().for_each(|s| *s = false);
            }
            if setpoint {
                self.setpoints[k] += 1;
            }
            let sample = self.sample(k);
            let h = self.nodes[k].handle(f, now_us, &sample);
            if let Some(kind) = h.event {
                self.events.push(Event {
                    t_us: now_us,
                    node: me.get(),
                    kind,
                });
            }
            if let (Some(duty), true) = (h.applied, self.cfg.record) {
                self.log.applied.push(AppliedDuty {
                    node: me.get(),
                    seq: f.seq,
                    duty,
                    step: self.steps,
                });
            }
            if let Some(m) = h.reply {
                self.send(k, f.seq, m);
            }
            if setpoint && self.cfg.clock == Clock::LockStep {
                self.seen[k] = true;
                let all = self.seen.iter().zip(&self.present).all(|(s, p)| *s || !*p);
                if all {
                    self.advance(now_us);
                    self.seen.iter_mut().for_each(|s| *s = false);
                }
            }
        }
    }
}
