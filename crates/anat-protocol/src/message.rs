//! Typed messages, their payload layouts and range checks.
//!
//! All multi-byte fields are little-endian. See `docs/protocol.md` for the
//! normative description; this module is its executable form.

/// Joints (H-bridge channels) per motor node.
pub const CHANNELS: usize = 2;

/// Protocol version reported in [`Pong`]: version 2 adds the group exchange
/// ([`MsgType::SyncDuty`]) and runs the line at 2 Mbaud.
pub const PROTOCOL_VERSION: u8 = 2;

/// Most nodes one [`MsgType::SyncDuty`] addresses (its payload is 4 bytes a
/// node, at most [`MAX_PAYLOAD`](crate::frame::MAX_PAYLOAD) = 24).
pub const MAX_GROUP: usize = 6;

/// Payload bytes per node of a [`MsgType::SyncDuty`]: one `i16` duty per channel.
pub const GROUP_ENTRY: usize = 2 * CHANNELS;

/// Full-scale duty: `duty / DUTY_FULL` is the signed fraction of full PWM.
pub const DUTY_FULL: i16 = 32767;

/// Shortest and longest accepted watchdog timeouts in ms.
pub const WATCHDOG_MS_RANGE: core::ops::RangeInclusive<u16> = 1..=10_000;

/// Watchdog timeout a node uses after power-on, in ms.
pub const DEFAULT_WATCHDOG_MS: u16 = 50;

/// Message type codes. Host → node codes are `0x01..=0x7F`, node → host codes
/// have the top bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
#[non_exhaustive]
pub enum MsgType {
    /// Host → node: are you there? Answered by [`MsgType::Pong`].
    Ping = 0x01,
    /// Host → node: Disabled → Enabled. Answered by Ack/Nack.
    Enable = 0x02,
    /// Host → node: any state → Disabled, clears a latched fault. Ack.
    Disable = 0x03,
    /// Host → node: any state → Fault (e-stop latched). Ack.
    EStop = 0x04,
    /// Host → node: PWM duty per channel. Answered by State (or Nack).
    SetDuty = 0x05,
    /// Host → node: motor-current (torque) set-point per channel. State or Nack.
    SetCurrent = 0x06,
    /// Host → node: request a State reply in any state.
    GetState = 0x07,
    /// Host → node: configuration (only in Disabled). Ack/Nack.
    Configure = 0x08,
    /// Host → node: request the node's error counters. Answered by Stats.
    GetStats = 0x09,
    /// Host → every node (broadcast only): the group exchange of protocol
    /// version 2. One duty pair per node, node `a` at entry `a − 1`; every
    /// node of the group answers with a State in its time slot, in address order.
    SyncDuty = 0x0A,
    /// Node → host: reply to Ping.
    Pong = 0x81,
    /// Node → host: encoder counts, currents, status flags, timestamp.
    State = 0x82,
    /// Node → host: command accepted.
    Ack = 0x83,
    /// Node → host: command refused, with an error code.
    Nack = 0x84,
    /// Node → host: the node's error counters.
    Stats = 0x85,
}

impl MsgType {
    /// Every message type, commands first.
    pub const ALL: [MsgType; 15] = [
        MsgType::Ping,
        MsgType::Enable,
        MsgType::Disable,
        MsgType::EStop,
        MsgType::SetDuty,
        MsgType::SetCurrent,
        MsgType::GetState,
        MsgType::Configure,
        MsgType::GetStats,
        MsgType::SyncDuty,
        MsgType::Pong,
        MsgType::State,
        MsgType::Ack,
        MsgType::Nack,
        MsgType::Stats,
    ];

    /// The type with code `code`, if any.
    ///
    /// ```
    /// use anat_protocol::MsgType;
    /// assert_eq!(MsgType::from_code(0x05), Some(MsgType::SetDuty));
    /// assert_eq!(MsgType::from_code(0x42), None);
    /// ```
    pub const fn from_code(code: u8) -> Option<MsgType> {
        Some(match code {
            0x01 => MsgType::Ping,
            0x02 => MsgType::Enable,
            0x03 => MsgType::Disable,
            0x04 => MsgType::EStop,
            0x05 => MsgType::SetDuty,
            0x06 => MsgType::SetCurrent,
            0x07 => MsgType::GetState,
            0x08 => MsgType::Configure,
            0x09 => MsgType::GetStats,
            0x0A => MsgType::SyncDuty,
            0x81 => MsgType::Pong,
            0x82 => MsgType::State,
            0x83 => MsgType::Ack,
            0x84 => MsgType::Nack,
            0x85 => MsgType::Stats,
            _ => return None,
        })
    }

    /// The wire code.
    pub const fn code(self) -> u8 {
        self as u8
    }

    /// The type with the given [`name`](Self::name).
    pub fn from_name(name: &str) -> Option<MsgType> {
        MsgType::ALL.into_iter().find(|t| t.name() == name)
    }

    /// Name used in `docs/protocol.md` and the test-vector file.
    pub const fn name(self) -> &'static str {
        match self {
            MsgType::Ping => "Ping",
            MsgType::Enable => "Enable",
            MsgType::Disable => "Disable",
            MsgType::EStop => "EStop",
            MsgType::SetDuty => "SetDuty",
            MsgType::SetCurrent => "SetCurrent",
            MsgType::GetState => "GetState",
            MsgType::Configure => "Configure",
            MsgType::GetStats => "GetStats",
            MsgType::SyncDuty => "SyncDuty",
            MsgType::Pong => "Pong",
            MsgType::State => "State",
            MsgType::Ack => "Ack",
            MsgType::Nack => "Nack",
            MsgType::Stats => "Stats",
        }
    }

    /// Payload length in bytes. Every type but [`MsgType::SyncDuty`] has this
    /// fixed length; a SyncDuty carries [`GROUP_ENTRY`] bytes per node, and
    /// this is its length for one node (see [`MsgType::payload_len_ok`]).
    pub const fn payload_len(self) -> usize {
        match self {
            MsgType::Ping
            | MsgType::Enable
            | MsgType::Disable
            | MsgType::EStop
            | MsgType::GetState
            | MsgType::GetStats => 0,
            MsgType::SetDuty | MsgType::SetCurrent => 4,
            MsgType::SyncDuty => GROUP_ENTRY,
            MsgType::Configure => 2 + CHANNELS * 8,
            MsgType::Pong => 4,
            MsgType::State => 6 + CHANNELS * 6,
            MsgType::Ack => 1,
            MsgType::Nack => 3,
            MsgType::Stats => 10,
        }
    }

    /// `true` if a payload of `len` bytes is one this type can have: its
    /// fixed length, or for [`MsgType::SyncDuty`] a whole number of
    /// [`GROUP_ENTRY`]s for 1 to [`MAX_GROUP`] nodes.
    ///
    /// ```
    /// use anat_protocol::MsgType;
    /// assert!(MsgType::SyncDuty.payload_len_ok(12));
    /// assert!(!MsgType::SyncDuty.payload_len_ok(10));
    /// assert!(!MsgType::SyncDuty.payload_len_ok(0));
    /// assert!(!MsgType::SetDuty.payload_len_ok(8));
    /// ```
    pub const fn payload_len_ok(self, len: usize) -> bool {
        match self {
            MsgType::SyncDuty => {
                len.is_multiple_of(GROUP_ENTRY)
                    && len >= GROUP_ENTRY
                    && len <= MAX_GROUP * GROUP_ENTRY
            }
            _ => len == self.payload_len(),
        }
    }

    /// Bytes on the wire: header + payload + CRC, plus one COBS overhead byte
    /// and the `0x00` delimiter (a SyncDuty for one node; see [`Message::wire_len`]).
    pub const fn wire_len(self) -> usize {
        crate::frame::HEADER_LEN + self.payload_len() + crate::frame::CRC_LEN + 2
    }

    /// `true` if the type may only be sent to [`Address::BROADCAST`](crate::Address::BROADCAST)
    /// ([`MsgType::SyncDuty`]).
    pub const fn broadcast_only(self) -> bool {
        matches!(self, MsgType::SyncDuty)
    }

    /// `true` for host → node commands.
    pub const fn is_command(self) -> bool {
        (self as u8) & 0x80 == 0
    }

    /// `true` if the type may be sent to [`Address::BROADCAST`](crate::Address::BROADCAST).
    /// Broadcast frames are never answered, but for [`MsgType::SyncDuty`],
    /// whose group answers in time slots.
    pub const fn broadcast_allowed(self) -> bool {
        matches!(
            self,
            MsgType::Enable | MsgType::Disable | MsgType::EStop | MsgType::SyncDuty
        )
    }
}

/// Per-channel node configuration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ChannelConfig {
    /// Largest |duty| the node applies, `0..=32767` (same scale as duty).
    /// Larger commands are clamped and flag [`Status::DUTY_LIMITED`].
    pub duty_limit: u16,
    /// Over-current trip level in mA, `0..=32767`; `0` disables the trip.
    pub current_limit_ma: u16,
    /// Quadrature counts per motor revolution for the index-pulse check;
    /// `0` disables the check.
    pub counts_per_rev: u32,
}

/// Node configuration ([`MsgType::Configure`] payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Config {
    /// Watchdog timeout in ms, within [`WATCHDOG_MS_RANGE`].
    pub watchdog_ms: u16,
    /// Per-channel settings.
    pub channels: [ChannelConfig; CHANNELS],
}

impl Default for Config {
    /// The node's power-on configuration.
    fn default() -> Self {
        Config {
            watchdog_ms: DEFAULT_WATCHDOG_MS,
            channels: [ChannelConfig {
                duty_limit: DUTY_FULL as u16,
                current_limit_ma: 0,
                counts_per_rev: 0,
            }; CHANNELS],
        }
    }
}

/// Node identity ([`MsgType::Pong`] payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Pong {
    /// Protocol version the node implements (non-zero; this document is 1).
    pub protocol_version: u8,
    /// Populated channels, `1..=2`.
    pub channels: u8,
    /// Firmware version, free-form (e.g. `major << 8 | minor`).
    pub firmware_version: u16,
}

/// Node status flags ([`State::status`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Status(pub u16);

impl Status {
    /// The node is Enabled (PWM applied).
    pub const ENABLED: u16 = 1 << 0;
    /// A fault is latched (node in Fault state, PWM off).
    pub const FAULT: u16 = 1 << 1;
    /// Latched cause: the watchdog expired.
    pub const FAULT_WATCHDOG: u16 = 1 << 2;
    /// Latched cause: an e-stop command.
    pub const FAULT_ESTOP: u16 = 1 << 3;
    /// Latched cause: a channel exceeded its current limit.
    pub const FAULT_OVERCURRENT: u16 = 1 << 4;
    /// Latched cause: the H-bridge reported a fault.
    pub const FAULT_DRIVER: u16 = 1 << 5;
    /// The last duty command was clamped to the configured duty limit.
    pub const DUTY_LIMITED: u16 = 1 << 6;
    /// An index-pulse count check failed since the last State reply.
    pub const ENCODER_WARN: u16 = 1 << 7;
    /// The node runs its current loop (last set-point was SetCurrent).
    pub const CURRENT_MODE: u16 = 1 << 8;
    /// The node dropped a bad frame since the last State reply.
    pub const RX_ERROR: u16 = 1 << 9;
    /// All fault-cause bits.
    pub const FAULT_CAUSES: u16 =
        Self::FAULT_WATCHDOG | Self::FAULT_ESTOP | Self::FAULT_OVERCURRENT | Self::FAULT_DRIVER;
    /// Bits that must be zero in protocol version 1.
    pub const RESERVED: u16 = 0xFC00;

    /// `true` if all bits of `mask` are set.
    pub const fn has(self, mask: u16) -> bool {
        self.0 & mask == mask
    }

    /// `true` if the flags are self-consistent: no reserved bit, never Enabled
    /// and Fault together, and a fault cause only together with Fault.
    ///
    /// ```
    /// use anat_protocol::Status;
    /// assert!(Status(Status::FAULT | Status::FAULT_WATCHDOG).is_valid());
    /// assert!(!Status(Status::ENABLED | Status::FAULT).is_valid());
    /// assert!(!Status(Status::FAULT_ESTOP).is_valid());
    /// ```
    pub const fn is_valid(self) -> bool {
        let b = self.0;
        let fault = b & Self::FAULT != 0;
        b & Self::RESERVED == 0
            && !(fault && b & Self::ENABLED != 0)
            && (fault || b & Self::FAULT_CAUSES == 0)
    }
}

/// One channel of a [`State`] reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ChannelState {
    /// Quadrature encoder count (wraps modulo 2^32).
    pub encoder: i32,
    /// Measured motor current in mA (signed like duty).
    pub current_ma: i16,
}

/// Node state ([`MsgType::State`] payload), sampled when the request's
/// delimiter arrived, before the new set-point is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct State {
    /// Node clock in µs (wraps modulo 2^32, ≈ 71.6 min).
    pub timestamp_us: u32,
    /// Status flags.
    pub status: Status,
    /// Per-channel measurements (unpopulated channels report zeros).
    pub channels: [ChannelState; CHANNELS],
}

/// Why a node refused a command ([`Nack::code`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
#[non_exhaustive]
pub enum NackCode {
    /// Payload length wrong for the type; `arg` = expected length.
    BadLength = 1,
    /// A field is out of range; `arg` = its byte offset in the payload.
    BadValue = 2,
    /// SetDuty/SetCurrent while Disabled.
    NotEnabled = 3,
    /// Enable/SetDuty/SetCurrent while a fault is latched; `arg` = low byte of status.
    FaultLatched = 4,
    /// Configure while not Disabled.
    WrongState = 5,
    /// Known type the firmware does not implement (e.g. SetCurrent without a
    /// current loop), or an unknown command code; `arg` = the type code.
    Unsupported = 6,
}

impl NackCode {
    /// The code with value `v`, if any.
    pub const fn from_code(v: u8) -> Option<NackCode> {
        Some(match v {
            1 => NackCode::BadLength,
            2 => NackCode::BadValue,
            3 => NackCode::NotEnabled,
            4 => NackCode::FaultLatched,
            5 => NackCode::WrongState,
            6 => NackCode::Unsupported,
            _ => return None,
        })
    }

    /// Name used in the test-vector file.
    pub const fn name(self) -> &'static str {
        match self {
            NackCode::BadLength => "BadLength",
            NackCode::BadValue => "BadValue",
            NackCode::NotEnabled => "NotEnabled",
            NackCode::FaultLatched => "FaultLatched",
            NackCode::WrongState => "WrongState",
            NackCode::Unsupported => "Unsupported",
        }
    }
}

/// A refused command ([`MsgType::Nack`] payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Nack {
    /// Type code of the refused request (any byte: it may be an unknown code).
    pub request: u8,
    /// Why.
    pub code: NackCode,
    /// Evidence, meaning depends on `code`.
    pub arg: u8,
}

/// The node's wrapping error counters ([`MsgType::Stats`] payload).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Stats {
    /// Good frames addressed to this node (or broadcast).
    pub rx_frames: u16,
    /// Frames dropped for a CRC mismatch.
    pub crc_errors: u16,
    /// Frames dropped by framing: bad COBS, too short, overflow.
    pub framing_errors: u16,
    /// Frames with a good CRC refused for address, type, length or value.
    pub rejected: u16,
    /// Times the watchdog expired.
    pub watchdog_trips: u16,
}

/// A protocol message.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Message {
    /// See [`MsgType::Ping`].
    Ping,
    /// See [`MsgType::Enable`].
    Enable,
    /// See [`MsgType::Disable`].
    Disable,
    /// See [`MsgType::EStop`].
    EStop,
    /// PWM duty per channel in units of 1/32767 of full, `-32767..=32767`.
    SetDuty {
        /// Duty per channel.
        duty: [i16; CHANNELS],
    },
    /// Motor-current set-point per channel in mA, `-32767..=32767`
    /// (torque set-point: τ = k_t · N · i, see `anat_hw::motor`).
    SetCurrent {
        /// Current per channel.
        current_ma: [i16; CHANNELS],
    },
    /// See [`MsgType::GetState`].
    GetState,
    /// Configuration.
    Configure(Config),
    /// See [`MsgType::GetStats`].
    GetStats,
    /// The group exchange (protocol version 2): duty per channel of nodes
    /// `1..=nodes`, node `a` at `duty[a − 1]`; entries from `nodes` on are zero.
    /// Build it with [`Message::sync_duty`].
    SyncDuty {
        /// Nodes addressed, `1..=MAX_GROUP`.
        nodes: u8,
        /// Duty per node and channel, same scale as [`Message::SetDuty`].
        duty: [[i16; CHANNELS]; MAX_GROUP],
    },
    /// Reply to Ping.
    Pong(Pong),
    /// State reply.
    State(State),
    /// Command accepted.
    Ack {
        /// The accepted command.
        request: MsgType,
    },
    /// Command refused.
    Nack(Nack),
    /// Error counters.
    Stats(Stats),
}

/// A field that failed its range check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BadField {
    /// Field name as in `docs/protocol.md`.
    pub field: &'static str,
    /// Byte offset of the field in the payload.
    pub offset: usize,
}

fn duty_ok(v: i16) -> bool {
    v != i16::MIN
}

impl Message {
    /// The message's type.
    pub const fn msg_type(&self) -> MsgType {
        match self {
            Message::Ping => MsgType::Ping,
            Message::Enable => MsgType::Enable,
            Message::Disable => MsgType::Disable,
            Message::EStop => MsgType::EStop,
            Message::SetDuty { .. } => MsgType::SetDuty,
            Message::SetCurrent { .. } => MsgType::SetCurrent,
            Message::GetState => MsgType::GetState,
            Message::Configure(_) => MsgType::Configure,
            Message::GetStats => MsgType::GetStats,
            Message::SyncDuty { .. } => MsgType::SyncDuty,
            Message::Pong(_) => MsgType::Pong,
            Message::State(_) => MsgType::State,
            Message::Ack { .. } => MsgType::Ack,
            Message::Nack(_) => MsgType::Nack,
            Message::Stats(_) => MsgType::Stats,
        }
    }

    /// A [`Message::SyncDuty`] for nodes `1..=duty.len()` (node `a` gets
    /// `duty[a − 1]`); `None` for no node or more than [`MAX_GROUP`].
    ///
    /// ```
    /// use anat_protocol::Message;
    /// let m = Message::sync_duty(&[[1, 2], [3, 4], [5, 0]]).unwrap();
    /// assert_eq!(m.payload_len(), 12);
    /// assert_eq!(m.wire_len(), 21);
    /// assert!(Message::sync_duty(&[]).is_none());
    /// ```
    pub fn sync_duty(duty: &[[i16; CHANNELS]]) -> Option<Message> {
        if duty.is_empty() || duty.len() > MAX_GROUP {
            return None;
        }
        let mut d = [[0i16; CHANNELS]; MAX_GROUP];
        d[..duty.len()].copy_from_slice(duty);
        Some(Message::SyncDuty {
            nodes: duty.len() as u8,
            duty: d,
        })
    }

    /// This message's payload length in bytes.
    pub const fn payload_len(&self) -> usize {
        match self {
            Message::SyncDuty { nodes, .. } => *nodes as usize * GROUP_ENTRY,
            m => m.msg_type().payload_len(),
        }
    }

    /// Bytes this message takes on the wire in a frame, delimiter included.
    pub const fn wire_len(&self) -> usize {
        crate::frame::HEADER_LEN + self.payload_len() + crate::frame::CRC_LEN + 2
    }

    /// Range checks of every field (the same ones on encode and decode).
    ///
    /// ```
    /// use anat_protocol::Message;
    /// assert!(Message::SetDuty { duty: [-32767, 32767] }.validate().is_ok());
    /// let err = Message::SetDuty { duty: [0, i16::MIN] }.validate().unwrap_err();
    /// assert_eq!((err.field, err.offset), ("duty1", 2));
    /// ```
    pub fn validate(&self) -> Result<(), BadField> {
        let bad = |field, offset| Err(BadField { field, offset });
        match self {
            Message::SetDuty { duty } => {
                for (i, &d) in duty.iter().enumerate() {
                    if !duty_ok(d) {
                        return bad(if i == 0 { "duty0" } else { "duty1" }, 2 * i);
                    }
                }
            }
            Message::SetCurrent { current_ma } => {
                for (i, &c) in current_ma.iter().enumerate() {
                    if !duty_ok(c) {
                        return bad(if i == 0 { "cur0" } else { "cur1" }, 2 * i);
                    }
                }
            }
            Message::SyncDuty { nodes, duty } => {
                let n = usize::from(*nodes);
                if n == 0 || n > MAX_GROUP {
                    return bad("nodes", 0);
                }
                for (a, entry) in duty.iter().enumerate() {
                    for (i, &d) in entry.iter().enumerate() {
                        // Entries past the group are zero (one value per message).
                        if !duty_ok(d) || (a >= n && d != 0) {
                            return bad(
                                if i == 0 { "duty0" } else { "duty1" },
                                GROUP_ENTRY * a + 2 * i,
                            );
                        }
                    }
                }
            }
            Message::Configure(c) => {
                if !WATCHDOG_MS_RANGE.contains(&c.watchdog_ms) {
                    return bad("watchdog_ms", 0);
                }
                for (i, ch) in c.channels.iter().enumerate() {
                    let base = 2 + 8 * i;
                    if ch.duty_limit > DUTY_FULL as u16 {
                        return bad(if i == 0 { "duty_limit0" } else { "duty_limit1" }, base);
                    }
                    if ch.current_limit_ma > DUTY_FULL as u16 {
                        return bad(
                            if i == 0 {
                                "current_limit0"
                            } else {
                                "current_limit1"
                            },
                            base + 2,
                        );
                    }
                }
            }
            Message::Pong(p) => {
                if p.protocol_version == 0 {
                    return bad("protocol", 0);
                }
                if p.channels == 0 || usize::from(p.channels) > CHANNELS {
                    return bad("channels", 1);
                }
            }
            Message::State(s) => {
                if !s.status.is_valid() {
                    return bad("status", 4);
                }
            }
            Message::Ack { request } => {
                if !request.is_command() {
                    return bad("request", 0);
                }
            }
            Message::Ping
            | Message::Enable
            | Message::Disable
            | Message::EStop
            | Message::GetState
            | Message::GetStats
            | Message::Nack(_)
            | Message::Stats(_) => {}
        }
        Ok(())
    }

    /// Writes the payload into `out` (which must hold at least
    /// [`MsgType::payload_len`] bytes) and returns its length. Does not validate.
    pub(crate) fn write_payload(&self, out: &mut [u8]) -> Option<usize> {
        let mut w = Writer { out, at: 0 };
        match self {
            Message::Ping
            | Message::Enable
            | Message::Disable
            | Message::EStop
            | Message::GetState
            | Message::GetStats => {}
            Message::SetDuty { duty: v } | Message::SetCurrent { current_ma: v } => {
                for &x in v {
                    w.put(&x.to_le_bytes())?;
                }
            }
            Message::SyncDuty { nodes, duty } => {
                for entry in duty.iter().take(usize::from(*nodes)) {
                    for &x in entry {
                        w.put(&x.to_le_bytes())?;
                    }
                }
            }
            Message::Configure(c) => {
                w.put(&c.watchdog_ms.to_le_bytes())?;
                for ch in &c.channels {
                    w.put(&ch.duty_limit.to_le_bytes())?;
                    w.put(&ch.current_limit_ma.to_le_bytes())?;
                    w.put(&ch.counts_per_rev.to_le_bytes())?;
                }
            }
            Message::Pong(p) => {
                w.put(&[p.protocol_version, p.channels])?;
                w.put(&p.firmware_version.to_le_bytes())?;
            }
            Message::State(s) => {
                w.put(&s.timestamp_us.to_le_bytes())?;
                w.put(&s.status.0.to_le_bytes())?;
                for ch in &s.channels {
                    w.put(&ch.encoder.to_le_bytes())?;
                    w.put(&ch.current_ma.to_le_bytes())?;
                }
            }
            Message::Ack { request } => w.put(&[request.code()])?,
            Message::Nack(n) => w.put(&[n.request, n.code as u8, n.arg])?,
            Message::Stats(s) => {
                for v in [
                    s.rx_frames,
                    s.crc_errors,
                    s.framing_errors,
                    s.rejected,
                    s.watchdog_trips,
                ] {
                    w.put(&v.to_le_bytes())?;
                }
            }
        }
        Some(w.at)
    }

    /// Parses a payload whose length has already been checked with
    /// `t.payload_len_ok()`. Returns `Err` with the offending field for values
    /// that cannot even be represented (unknown Ack type, unknown Nack code);
    /// range checks are done by [`Message::validate`].
    pub(crate) fn read_payload(t: MsgType, p: &[u8]) -> Result<Message, BadField> {
        let mut r = Reader { p, at: 0 };
        let truncated = BadField {
            field: "payload",
            offset: p.len(),
        };
        let msg = match t {
            MsgType::Ping => Message::Ping,
            MsgType::Enable => Message::Enable,
            MsgType::Disable => Message::Disable,
            MsgType::EStop => Message::EStop,
            MsgType::GetState => Message::GetState,
            MsgType::GetStats => Message::GetStats,
            MsgType::SetDuty | MsgType::SetCurrent => {
                let a = r.i16().ok_or(truncated)?;
                let b = r.i16().ok_or(truncated)?;
                if t == MsgType::SetDuty {
                    Message::SetDuty { duty: [a, b] }
                } else {
                    Message::SetCurrent { current_ma: [a, b] }
                }
            }
            MsgType::SyncDuty => {
                let n = p.len() / GROUP_ENTRY;
                let mut duty = [[0i16; CHANNELS]; MAX_GROUP];
                for entry in duty.iter_mut().take(n) {
                    for x in entry.iter_mut() {
                        *x = r.i16().ok_or(truncated)?;
                    }
                }
                Message::SyncDuty {
                    nodes: n as u8,
                    duty,
                }
            }
            MsgType::Configure => {
                let watchdog_ms = r.u16().ok_or(truncated)?;
                let mut channels = [ChannelConfig {
                    duty_limit: 0,
                    current_limit_ma: 0,
                    counts_per_rev: 0,
                }; CHANNELS];
                for ch in &mut channels {
                    ch.duty_limit = r.u16().ok_or(truncated)?;
                    ch.current_limit_ma = r.u16().ok_or(truncated)?;
                    ch.counts_per_rev = r.u32().ok_or(truncated)?;
                }
                Message::Configure(Config {
                    watchdog_ms,
                    channels,
                })
            }
            MsgType::Pong => Message::Pong(Pong {
                protocol_version: r.u8().ok_or(truncated)?,
                channels: r.u8().ok_or(truncated)?,
                firmware_version: r.u16().ok_or(truncated)?,
            }),
            MsgType::State => {
                let timestamp_us = r.u32().ok_or(truncated)?;
                let status = Status(r.u16().ok_or(truncated)?);
                let mut channels = [ChannelState::default(); CHANNELS];
                for ch in &mut channels {
                    ch.encoder = r.i32().ok_or(truncated)?;
                    ch.current_ma = r.i16().ok_or(truncated)?;
                }
                Message::State(State {
                    timestamp_us,
                    status,
                    channels,
                })
            }
            MsgType::Ack => {
                let code = r.u8().ok_or(truncated)?;
                let request = MsgType::from_code(code).ok_or(BadField {
                    field: "request",
                    offset: 0,
                })?;
                Message::Ack { request }
            }
            MsgType::Nack => {
                let request = r.u8().ok_or(truncated)?;
                let code = NackCode::from_code(r.u8().ok_or(truncated)?).ok_or(BadField {
                    field: "code",
                    offset: 1,
                })?;
                let arg = r.u8().ok_or(truncated)?;
                Message::Nack(Nack { request, code, arg })
            }
            MsgType::Stats => Message::Stats(Stats {
                rx_frames: r.u16().ok_or(truncated)?,
                crc_errors: r.u16().ok_or(truncated)?,
                framing_errors: r.u16().ok_or(truncated)?,
                rejected: r.u16().ok_or(truncated)?,
                watchdog_trips: r.u16().ok_or(truncated)?,
            }),
        };
        Ok(msg)
    }
}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) -> Option<()> {
        let end = self.at.checked_add(bytes.len())?;
        self.out.get_mut(self.at..end)?.copy_from_slice(bytes);
        self.at = end;
        Some(())
    }
}

struct Reader<'a> {
    p: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> Option<[u8; N]> {
        let end = self.at.checked_add(N)?;
        let s = self.p.get(self.at..end)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        self.at = end;
        Some(a)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take::<1>().map(|a| a[0])
    }
    fn u16(&mut self) -> Option<u16> {
        self.take().map(u16::from_le_bytes)
    }
    fn i16(&mut self) -> Option<i16> {
        self.take().map(i16::from_le_bytes)
    }
    fn u32(&mut self) -> Option<u32> {
        self.take().map(u32::from_le_bytes)
    }
    fn i32(&mut self) -> Option<i32> {
        self.take().map(i32::from_le_bytes)
    }
}
