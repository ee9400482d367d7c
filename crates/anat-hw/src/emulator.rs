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
//! * [`Clock::LockStep`]: the plant advances one period when every node has
//!   received a set-point (SetDuty/SetCurrent) since the last advance, or when
//!   a node receives its second one (a lost command does not stall the plant);
//!   timestamps are plant time. Runs are then independent of scheduling: the
//!   host can run as fast as the link goes, and a seeded run is reproducible.
//!
//! The watchdog and the over-current timer always run on wall-clock time.

use crate::cobs;
use crate::drive::Drive;
use crate::error::{ErrorKind, FrameError};
use crate::frame::{Address, Frame, MAX_ENCODED, MAX_RAW, MAX_WIRE};
use crate::message::{
    ChannelState, Config, Message, MsgType, Nack, NackCode, Pong, State, Stats, Status, CHANNELS,
    PROTOCOL_VERSION,
};
use crate::plant::Plant;
use crate::transport::Transport;
use anat_core::{Model, SimConfig, Simulator};
use nalgebra::SVector;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use std::vec::Vec;

/// Firmware version the emulated nodes report in `Pong` (`0xE0` = emulator, minor 1).
pub const EMULATOR_FIRMWARE: u16 = 0xE001;

/// Largest number of periods a real-time emulator integrates in one go to
/// catch up with the wall clock before it skips ahead.
pub const MAX_CATCH_UP: u32 = 20;

/// How the emulator's plant time advances (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// With the wall clock.
    RealTime,
    /// One period per complete round of set-points.
    LockStep,
}

/// State of a node's state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NodeMode {
    /// Power-on state, bridges off.
    Disabled,
    /// PWM applied, watchdog running.
    Enabled,
    /// Latched fault, bridges off.
    Fault,
}

/// Something a node did that an operator (or a test) wants to see.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EventKind {
    /// Disabled → Enabled.
    Enabled,
    /// → Disabled (from Enabled or Fault).
    Disabled,
    /// EStop received: → Fault.
    EStop,
    /// Configure applied.
    Configured(Config),
    /// The watchdog expired: PWM off, fault latched. `since_feed_us` is the
    /// wall-clock time from the last feeding command to the PWM off.
    Watchdog {
        /// µs from the last feed to the trip.
        since_feed_us: u64,
    },
    /// A channel's |current| stayed above its limit for 1 ms.
    OverCurrent {
        /// Channel.
        channel: usize,
        /// Current at the trip, mA.
        current_ma: f64,
    },
    /// The plant failed to integrate (diverged); the emulator stops.
    PlantError,
}

/// A timestamped [`EventKind`] of one node.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Event {
    /// Wall-clock µs since the emulator started.
    pub t_us: u64,
    /// Node address.
    pub node: u8,
    /// What happened.
    pub kind: EventKind,
}

impl fmt::Display for Event {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let t = self.t_us as f64 * 1e-6;
        write!(f, "t={t:.4} s node {}: ", self.node)?;
        match self.kind {
            EventKind::Enabled => write!(f, "enabled"),
            EventKind::Disabled => write!(f, "disabled (PWM off)"),
            EventKind::EStop => write!(f, "e-stop: PWM off, fault latched"),
            EventKind::Configured(c) => write!(
                f,
                "configured: watchdog {} ms, cpr {}/{}, duty limit {}/{}, current limit {}/{} mA",
                c.watchdog_ms,
                c.channels[0].counts_per_rev,
                c.channels[1].counts_per_rev,
                c.channels[0].duty_limit,
                c.channels[1].duty_limit,
                c.channels[0].current_limit_ma,
                c.channels[1].current_limit_ma
            ),
            EventKind::Watchdog { since_feed_us } => write!(
                f,
                "watchdog expired: no command for {:.1} ms, PWM off, fault latched",
                since_feed_us as f64 * 1e-3
            ),
            EventKind::OverCurrent {
                channel,
                current_ma,
            } => write!(
                f,
                "over-current on channel {channel} ({current_ma:.0} mA): PWM off, fault latched"
            ),
            EventKind::PlantError => write!(f, "plant integration failed"),
        }
    }
}

/// What a node did with one good frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Handled {
    /// The reply (unicast only).
    pub reply: Option<Message>,
    /// The duty applied to the bridges, if the frame set one.
    pub applied: Option<[i16; CHANNELS]>,
    /// A state change worth reporting.
    pub event: Option<EventKind>,
}

/// The measurements a node reports, sampled by the emulator.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Sample {
    /// Node clock, µs (wraps).
    pub timestamp_us: u32,
    /// Per channel: count and current.
    pub channels: [ChannelState; CHANNELS],
}

/// One emulated motor node: the protocol's state machine, without I/O.
#[derive(Debug, Clone)]
pub struct Node {
    address: Address,
    channels: u8,
    mode: NodeMode,
    causes: u16,
    config: Config,
    duty: [i16; CHANNELS],
    duty_limited: bool,
    rx_error: bool,
    stats: Stats,
    last_feed_us: u64,
}

fn bump(c: &mut u16) {
    *c = c.wrapping_add(1);
}

impl Node {
    /// A node at `address` with `channels` (1 or 2) populated channels, in
    /// its power-on state (Disabled, default configuration).
    pub fn new(address: Address, channels: u8) -> Node {
        Node {
            address,
            channels: channels.clamp(1, CHANNELS as u8),
            mode: NodeMode::Disabled,
            causes: 0,
            config: Config::default(),
            duty: [0; CHANNELS],
            duty_limited: false,
            rx_error: false,
            stats: Stats::default(),
            last_feed_us: 0,
        }
    }

    /// The node's address.
    pub const fn address(&self) -> Address {
        self.address
    }

    /// Populated channels.
    pub const fn channels(&self) -> u8 {
        self.channels
    }

    /// State of the state machine.
    pub const fn mode(&self) -> NodeMode {
        self.mode
    }

    /// The configuration in force.
    pub const fn config(&self) -> &Config {
        &self.config
    }

    /// The error counters.
    pub const fn stats(&self) -> &Stats {
        &self.stats
    }

    /// `true` while the H-bridges are driven (Enabled).
    pub fn bridge_on(&self) -> bool {
        self.mode == NodeMode::Enabled
    }

    /// The duty on the bridges (0 unless Enabled).
    pub fn duty(&self) -> [i16; CHANNELS] {
        if self.bridge_on() {
            self.duty
        } else {
            [0; CHANNELS]
        }
    }

    /// The status word as a State reply reports it (without clearing anything).
    pub fn status(&self) -> Status {
        let mut s = match self.mode {
            NodeMode::Disabled => 0,
            NodeMode::Enabled => Status::ENABLED,
            NodeMode::Fault => Status::FAULT | self.causes,
        };
        if self.duty_limited {
            s |= Status::DUTY_LIMITED;
        }
        if self.rx_error {
            s |= Status::RX_ERROR;
        }
        Status(s)
    }

    fn fault(&mut self, cause: u16) {
        self.mode = NodeMode::Fault;
        self.causes |= cause;
        self.duty = [0; CHANNELS];
    }

    /// Counts a dropped candidate that this node saw.
    pub fn bad_frame(&mut self, kind: ErrorKind) {
        match kind {
            ErrorKind::BadCrc => bump(&mut self.stats.crc_errors),
            ErrorKind::Overflow | ErrorKind::Cobs | ErrorKind::TooShort => {
                bump(&mut self.stats.framing_errors)
            }
            _ => bump(&mut self.stats.rejected),
        }
        self.rx_error = true;
    }

    /// The Nack for a good-CRC frame addressed to this node that failed a
    /// later check (`error` is its decode error), counting it as rejected.
    /// `None` when the protocol wants silence (bad address, a reply type).
    pub fn reject(&mut self, request: u8, error: &FrameError) -> Option<Message> {
        self.bad_frame(error.kind());
        if request & 0x80 != 0 {
            return None;
        }
        let (code, arg) = match *error {
            FrameError::UnknownType { code } => (NackCode::Unsupported, code),
            FrameError::BadLength { expected, .. } => {
                (NackCode::BadLength, u8::try_from(expected).unwrap_or(0))
            }
            FrameError::BadValue { offset, .. } => {
                (NackCode::BadValue, u8::try_from(offset).unwrap_or(0))
            }
            _ => return None,
        };
        Some(Message::Nack(Nack { request, code, arg }))
    }

    fn nack(request: MsgType, code: NackCode, arg: u8) -> Option<Message> {
        Some(Message::Nack(Nack {
            request: request.code(),
            code,
            arg,
        }))
    }

    fn state_reply(&mut self, sample: &Sample) -> Option<Message> {
        let status = self.status();
        self.rx_error = false;
        let mut channels = sample.channels;
        for c in channels.iter_mut().skip(usize::from(self.channels)) {
            *c = ChannelState::default();
        }
        Some(Message::State(State {
            timestamp_us: sample.timestamp_us,
            status,
            channels,
        }))
    }

    /// Acts on a good frame addressed to this node or broadcast, at wall
    /// time `now_us`; `sample` is the node's measurement at the frame's
    /// delimiter. Broadcast frames get no reply.
    pub fn handle(&mut self, frame: &Frame, now_us: u64, sample: &Sample) -> Handled {
        let mut h = Handled::default();
        let t = frame.message.msg_type();
        if !t.is_command() {
            bump(&mut self.stats.rejected);
            self.rx_error = true;
            return h;
        }
        bump(&mut self.stats.rx_frames);
        let fault_arg = (self.status().0 & 0xFF) as u8;
        let reply = match frame.message {
            Message::Ping => Some(Message::Pong(Pong {
                protocol_version: PROTOCOL_VERSION,
                channels: self.channels,
                firmware_version: EMULATOR_FIRMWARE,
            })),
            Message::Enable => match self.mode {
                NodeMode::Disabled => {
                    self.mode = NodeMode::Enabled;
                    self.duty = [0; CHANNELS];
                    self.duty_limited = false;
                    self.last_feed_us = now_us;
                    h.event = Some(EventKind::Enabled);
                    Some(Message::Ack { request: t })
                }
                NodeMode::Enabled => {
                    self.last_feed_us = now_us;
                    Some(Message::Ack { request: t })
                }
                NodeMode::Fault => Self::nack(t, NackCode::FaultLatched, fault_arg),
            },
            Message::Disable => {
                if self.mode != NodeMode::Disabled {
                    h.event = Some(EventKind::Disabled);
                }
                self.mode = NodeMode::Disabled;
                self.causes = 0;
                self.duty = [0; CHANNELS];
                Some(Message::Ack { request: t })
            }
            Message::EStop => {
                if self.causes & Status::FAULT_ESTOP == 0 || self.mode != NodeMode::Fault {
                    h.event = Some(EventKind::EStop);
                }
                self.fault(Status::FAULT_ESTOP);
                Some(Message::Ack { request: t })
            }
            Message::SetDuty { duty } => {
                if self.channels < 2 && duty[1] != 0 {
                    // The firmware checks this before the state (protocol §4).
                    self.stats.rx_frames = self.stats.rx_frames.wrapping_sub(1);
                    bump(&mut self.stats.rejected);
                    Self::nack(t, NackCode::BadValue, 2)
                } else {
                    match self.mode {
                        NodeMode::Disabled => Self::nack(t, NackCode::NotEnabled, 0),
                        NodeMode::Fault => Self::nack(t, NackCode::FaultLatched, fault_arg),
                        NodeMode::Enabled => {
                            let reply = self.state_reply(sample);
                            let mut limited = false;
                            for (i, d) in duty.iter().enumerate() {
                                let lim = self.config.channels[i].duty_limit.min(32767) as i16;
                                let c = (*d).clamp(-lim, lim);
                                limited |= c != *d;
                                self.duty[i] = c;
                            }
                            self.duty_limited = limited;
                            self.last_feed_us = now_us;
                            h.applied = Some(self.duty);
                            reply
                        }
                    }
                }
            }
            Message::SetCurrent { .. } => Self::nack(t, NackCode::Unsupported, t.code()),
            Message::GetState => self.state_reply(sample),
            Message::Configure(c) => {
                if self.mode == NodeMode::Disabled {
                    self.config = c;
                    h.event = Some(EventKind::Configured(c));
                    Some(Message::Ack { request: t })
                } else {
                    Self::nack(t, NackCode::WrongState, 0)
                }
            }
            Message::GetStats => Some(Message::Stats(self.stats)),
            _ => None,
        };
        if !frame.address.is_broadcast() {
            h.reply = reply;
        }
        h
    }

    /// The watchdog at wall time `now_us`: trips (PWM off, fault latched,
    /// counter + 1) when Enabled and not fed for `watchdog_ms`. Returns the
    /// time since the last feed when it tripped.
    pub fn check_watchdog(&mut self, now_us: u64) -> Option<u64> {
        let since = now_us.saturating_sub(self.last_feed_us);
        if self.mode == NodeMode::Enabled && since >= self.watchdog_us() {
            self.fault(Status::FAULT_WATCHDOG);
            bump(&mut self.stats.watchdog_trips);
            return Some(since);
        }
        None
    }

    /// The watchdog timeout in µs.
    pub fn watchdog_us(&self) -> u64 {
        u64::from(self.config.watchdog_ms) * 1000
    }

    /// When the watchdog would expire (wall µs), if it runs.
    pub fn watchdog_deadline_us(&self) -> Option<u64> {
        (self.mode == NodeMode::Enabled).then(|| self.last_feed_us + self.watchdog_us())
    }

    /// Latches an over-current fault.
    pub fn trip_over_current(&mut self) {
        self.fault(Status::FAULT_OVERCURRENT);
    }
}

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
        }
    }

    /// Time per byte at `baud` (8N1: 10 bit times).
    pub fn byte_time_at(baud: u32) -> Duration {
        Duration::from_nanos(10_000_000_000 / u64::from(baud.max(1)))
    }
}

/// Errors of the emulator.
#[derive(Debug)]
#[non_exhaustive]
pub enum EmulatorError<E> {
    /// The configuration does not fit the model.
    Config(String),
    /// The plant could not be built or diverged.
    Plant(anat_core::Error),
    /// The transport failed.
    Transport(E),
}

impl<E: fmt::Display> fmt::Display for EmulatorError<E> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EmulatorError::Config(s) => write!(f, "emulator configuration: {s}"),
            EmulatorError::Plant(e) => write!(f, "emulated plant: {e}"),
            EmulatorError::Transport(e) => write!(f, "emulator link: {e}"),
        }
    }
}

impl<E: fmt::Debug + fmt::Display> std::error::Error for EmulatorError<E> {}

struct Channel {
    node: usize,
    channel: usize,
}

/// The emulated nodes and the plant they drive (module docs).
pub struct Emulator<const N: usize> {
    cfg: EmulatorConfig,
    plant: Plant<N>,
    nodes: Vec<Node>,
    present: Vec<bool>,
    /// Per joint: its node and channel.
    joints: [Channel; N],
    /// Per node and channel: its joint.
    joint_of: Vec<[Option<usize>; CHANNELS]>,
    rx: [u8; MAX_ENCODED],
    rx_len: usize,
    rx_overflow: bool,
    tx: Vec<u8>,
    seen: Vec<bool>,
    setpoints: Vec<u64>,
    over: Vec<[bool; CHANNELS]>,
    steps: u64,
    period_us: u64,
    overruns: u64,
    skipped: u64,
    events: Vec<Event>,
    log: EmulatorLog<N>,
    failed: Option<anat_core::Error>,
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
            return Err(EmulatorError::Config(format!(
                "nodes with {:?} channels do not drive exactly {N} joints",
                cfg.channels
            )));
        }
        if cfg.channels.len() > 254 {
            return Err(EmulatorError::Config("more than 254 nodes".into()));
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
            let addr = Address::node(k as u8 + 1)
                .ok_or_else(|| EmulatorError::Config("node address".into()))?;
            nodes.push(Node::new(addr, c));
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
        Ok(Emulator {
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

    /// Node clock: plant time (plus time skipped in overruns), µs.
    fn node_time_us(&self) -> u64 {
        (self.steps + self.skipped) * self.period_us
    }

    /// Sets every joint's bridge in the plant from its node's duty and mode.
    fn sync_bridges(&mut self) {
        for j in 0..N {
            let ch = &self.joints[j];
            let (duty, on) = match self.nodes.get(ch.node) {
                Some(n) if n.bridge_on() => (n.duty()[ch.channel], true),
                _ => (0, false),
            };
            self.plant
                .set_bridge(j, crate::motor::fraction_from_duty(duty), on);
        }
    }

    /// Current of joint `j` with its node's present duty, A.
    fn current_a(&self, j: usize) -> f64 {
        let Some(ch) = self.joints.get(j) else {
            return 0.0;
        };
        let Some(node) = self.nodes.get(ch.node) else {
            return 0.0;
        };
        if !node.bridge_on() {
            return 0.0;
        }
        let duty = node.duty()[ch.channel];
        self.plant.drives()[j]
            .motor
            .forward(duty, self.plant.v()[j])
            .current_a
    }

    fn sample(&self, node: usize) -> Sample {
        let mut s = Sample {
            timestamp_us: self.node_time_us() as u32,
            ..Sample::default()
        };
        let (Some(map), Some(n)) = (self.joint_of.get(node), self.nodes.get(node)) else {
            return s;
        };
        for (ch, j) in map.iter().enumerate() {
            if let Some(j) = *j {
                let mut d = self.plant.drives()[j];
                let cpr = n.config().channels[ch].counts_per_rev;
                if cpr != 0 {
                    d.counts_per_rev = cpr;
                }
                let ma = (self.current_a(j) * 1000.0).round();
                s.channels[ch] = ChannelState {
                    encoder: d.counts(self.plant.q()[j]) as i32,
                    current_ma: ma.clamp(-32768.0, 32767.0) as i16,
                };
            }
        }
        s
    }

    /// Integrates one plant period with the torques the motors give now.
    fn advance(&mut self, now_us: u64) {
        if self.failed.is_some() {
            return;
        }
        // Over-current: above the limit at two successive periods = for 1 ms.
        for j in 0..N {
            let ch = &self.joints[j];
            let (k, c) = (ch.node, ch.channel);
            let i_ma = self.current_a(j) * 1000.0;
            let Some(node) = self.nodes.get_mut(k) else {
                continue;
            };
            let lim = node.config().channels[c].current_limit_ma;
            let over = node.bridge_on() && lim != 0 && i_ma.abs() > f64::from(lim);
            let Some(flags) = self.over.get_mut(k) else {
                continue;
            };
            if over && flags[c] {
                node.trip_over_current();
                self.events.push(Event {
                    t_us: now_us,
                    node: node.address().get(),
                    kind: EventKind::OverCurrent {
                        channel: c,
                        current_ma: i_ma,
                    },
                });
            }
            flags[c] = over;
        }
        // A node that tripped above drives neither channel.
        self.sync_bridges();
        match self.plant.step() {
            Ok(()) => {
                self.steps += 1;
                if self.cfg.record {
                    self.log.plant_q.push(*self.plant.q());
                }
            }
            Err(e) => {
                self.failed = Some(e);
                self.events.push(Event {
                    t_us: now_us,
                    node: 0,
                    kind: EventKind::PlantError,
                });
            }
        }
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

    fn bad_on_bus(&mut self, kind: ErrorKind) {
        for (n, p) in self.nodes.iter_mut().zip(&self.present) {
            if *p {
                n.bad_frame(kind);
            }
        }
    }

    fn candidate(&mut self, enc: &[u8], now_us: u64) {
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

    fn send(&mut self, node: usize, seq: u8, message: Message) {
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

    fn frame(&mut self, f: &Frame, now_us: u64) {
        let t = f.message.msg_type();
        let setpoint = matches!(t, MsgType::SetDuty | MsgType::SetCurrent);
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

    /// Runs the watchdogs at wall time `now_us`.
    pub fn check_watchdogs(&mut self, now_us: u64) {
        for n in self.nodes.iter_mut() {
            if let Some(since_feed_us) = n.check_watchdog(now_us) {
                self.events.push(Event {
                    t_us: now_us,
                    node: n.address().get(),
                    kind: EventKind::Watchdog { since_feed_us },
                });
            }
        }
    }

    fn next_watchdog_us(&self) -> Option<u64> {
        self.nodes
            .iter()
            .filter_map(Node::watchdog_deadline_us)
            .min()
    }

    /// Serves `port` until `stop` is set (returns `Ok`), the transport fails
    /// or the plant diverges. `on_event` sees every [`Event`] as it happens.
    pub fn run<T: Transport>(
        &mut self,
        port: &mut T,
        stop: &AtomicBool,
        mut on_event: impl FnMut(&Event),
    ) -> Result<(), EmulatorError<T::Error>> {
        let start = Instant::now();
        let us = |t: Instant| t.saturating_duration_since(start).as_micros() as u64;
        let mut next_tick_us = self.period_us;
        let mut buf = [0u8; 256];
        let realtime = self.cfg.clock == Clock::RealTime;
        while !stop.load(Ordering::Relaxed) {
            let now = us(Instant::now());
            let mut wake = now + 5_000;
            if realtime {
                wake = wake.min(next_tick_us);
            }
            if let Some(w) = self.next_watchdog_us() {
                wake = wake.min(w);
            }
            // Behind schedule the timeout is zero: input is still served
            // between the catch-up steps.
            let timeout = Duration::from_micros(wake.saturating_sub(now));
            let n = port
                .read(&mut buf, timeout)
                .map_err(EmulatorError::Transport)?;
            let t_rx = Instant::now();
            let now = us(t_rx);
            // Watchdogs first: a command arriving after the timeout is too late.
            self.check_watchdogs(now);
            if n > 0 {
                self.receive(buf.get(..n).unwrap_or(&[]), now);
            }
            if !self.tx.is_empty() {
                let tx = self.take_tx();
                if let Some(bt) = self.cfg.byte_time {
                    // Request bytes arriving, then the reply shifting out.
                    let wire = bt.saturating_mul((n + tx.len()) as u32);
                    let until = t_rx + wire;
                    let left = until.saturating_duration_since(Instant::now());
                    if !left.is_zero() {
                        std::thread::sleep(left);
                    }
                }
                port.write_all(&tx).map_err(EmulatorError::Transport)?;
            }
            if realtime {
                let now = us(Instant::now());
                if now >= next_tick_us && self.failed.is_none() {
                    let behind = (now - next_tick_us) / self.period_us;
                    if behind >= u64::from(MAX_CATCH_UP) {
                        // Too far behind: skip ahead, the plant loses that time.
                        self.overruns += 1;
                        self.skipped += behind;
                        next_tick_us += behind * self.period_us;
                    }
                    self.advance(next_tick_us);
                    next_tick_us += self.period_us;
                }
            }
            for e in self.events.drain(..) {
                on_event(&e);
            }
            if let Some(e) = self.failed.take() {
                return Err(EmulatorError::Plant(e));
            }
        }
        Ok(())
    }
}
