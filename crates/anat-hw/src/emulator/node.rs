//! One emulated motor node: the protocol's state machine (Disabled /
//! Enabled / Fault, Configure, watchdog, e-stop, over-current, counters),
//! without I/O and without a clock of its own (times come from the caller).

use crate::error::{ErrorKind, FrameError};
use crate::frame::{Address, Frame};
use crate::message::{
    ChannelState, Config, Message, MsgType, Nack, NackCode, Pong, State, Stats, Status, CHANNELS,
    PROTOCOL_VERSION,
};
use std::fmt;

/// Firmware version the emulated nodes report in `Pong` (`0xE0` = emulator, minor 1).
pub const EMULATOR_FIRMWARE: u16 = 0xE001;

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
        /// Channel, counted from 1.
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
    protocol_version: u8,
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
            protocol_version: PROTOCOL_VERSION,
        }
    }

    /// The same node reporting protocol `version` in its Pong (an older
    /// node, for the version check). A node of version 1 does not know
    /// [`MsgType::SyncDuty`]: it drops it as an unknown broadcast.
    pub fn with_protocol_version(mut self, version: u8) -> Node {
        self.protocol_version = version;
        self
    }

    /// The protocol version this node reports.
    pub const fn protocol_version(&self) -> u8 {
        self.protocol_version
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
                protocol_version: self.protocol_version,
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
            Message::SetDuty { duty } => self.set_duty(t, duty, now_us, sample, &mut h),
            Message::SyncDuty { .. } if self.protocol_version < 2 => {
                bump(&mut self.stats.rejected);
                self.rx_error = true;
                None
            }
            Message::SyncDuty { nodes, duty } => {
                // Node `a` of the group takes entry `a - 1`; a node past the
                // group neither acts nor answers.
                let a = usize::from(self.address.get());
                match duty.get(a.wrapping_sub(1)) {
                    Some(&d) if a <= usize::from(nodes) => {
                        let r = self.set_duty(t, d, now_us, sample, &mut h);
                        h.reply = r;
                        return h;
                    }
                    _ => None,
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

    /// A SetDuty, or this node's entry of a SyncDuty: the State (sampled
    /// before the new duty applies) or a Nack.
    fn set_duty(
        &mut self,
        t: MsgType,
        duty: [i16; CHANNELS],
        now_us: u64,
        sample: &Sample,
        h: &mut Handled,
    ) -> Option<Message> {
        let fault_arg = (self.status().0 & 0xFF) as u8;
        if self.channels < 2 && duty[1] != 0 {
            // The firmware checks this before the state (protocol §4).
            self.stats.rx_frames = self.stats.rx_frames.wrapping_sub(1);
            bump(&mut self.stats.rejected);
            // The duty's offset in this node's payload entry.
            return Self::nack(t, NackCode::BadValue, 2);
        }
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
