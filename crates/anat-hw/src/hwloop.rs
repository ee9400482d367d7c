//! The host's fixed-rate control loop over the motor-node link, generic over
//! [`Transport`] (a serial port, a pseudo-terminal to the emulator, or the
//! in-memory link of the tests).
//!
//! # Start-up
//! A `0x00` flushes the line; each node is pinged (its `Pong` must report
//! protocol 1 and the expected channel count), disabled (clearing a fault left
//! from before), configured (watchdog, duty and current limits, encoder
//! counts per revolution from the [`Drive`]s), its state read (the measured
//! posture must be within [`HostConfig::start_tolerance`] of the start
//! posture), and enabled. Every request is retried up to
//! [`HostConfig::retries`] times. Encoders are incremental: count 0 is
//! position 0 unless [`HostConfig::home_at_start`] takes the counts read at
//! start-up as the start posture ([`RunReport::homing`] keeps the offsets).
//!
//! # One cycle (pipelined, protocol §7)
//! At each absolute deadline `start + k · period`:
//! 1. **read states**: the `State` replies to the previous cycle's `SetDuty`
//!    (normally already in the OS buffer); the nodes whose reply is missing
//!    after [`HostConfig::reply_grace`] are asked again with `GetState`, all
//!    in one write (up to `retries` rounds within [`HostConfig::retry_budget`]). A reply still
//!    missing is a *lost* reply; [`HostConfig::max_lost`] (K, default 3)
//!    consecutive lost replies of one node stop the run. A node reporting
//!    `FAULT` (or no longer `ENABLED`) stops it too.
//! 2. **positions and velocities**: unwrapped encoder counts → joint
//!    positions; velocity by differentiation over the node timestamps,
//!    first-order filter at [`HostConfig::velocity_cutoff_hz`] (the same
//!    estimator as the simulator's `realistic` preset). The state is one
//!    period old when the new command takes effect; with
//!    [`HostConfig::predict`] the controller sees `q + v · period`.
//! 3. **desired sample**: trajectory at `t = k · period`, closed-loop IK.
//! 4. **controller**, 5. **torque limits** (clamped to the model's effort
//!    limits), 6. **torque → duty** through the motor model with the
//!    estimated joint speed (back-EMF compensation), clamped to the duty limit.
//! 7. **gate**: a non-finite torque or a duty outside the limits is never
//!    sent: it stops the run; so does a measured position outside the joint
//!    limits by more than [`HostConfig::position_margin`].
//! 8. **send**: one write, `0x00` then one `SetDuty` per node. On a shared
//!    return line ([`HostConfig::shared_line`]: several nodes answering on one
//!    line, an RS-485 bus) the replies must not overlap (protocol §7), so the
//!    host polls: `SetDuty` to a node, its `State` awaited (up to
//!    [`HostConfig::exchange_timeout`]), then the next node; the last node's
//!    reply is read at the next deadline as usual. Retry rounds go the same way.
//!
//! A deadline found already passed is a *miss*: counted, the cycles in
//! between are skipped (never run in a burst). With [`Pacing::FreeRun`] there
//! are no deadlines: each cycle starts when the previous one ends and waits
//! for its replies (for an emulator in lock-step, see
//! [`crate::emulator::Clock::LockStep`]).
//!
//! # Stop
//! Whatever the reason (end of the trajectory, the stop flag, a fault), the
//! loop ends with the safe stop: `Disable` broadcast twice, then to each node
//! until it acknowledges, then `GetStats`. [`StopReason::exit_code`] is the
//! process exit code of `anat run`:
//!
//! | code | meaning |
//! |---|---|
//! | 0 | completed, every node disabled |
//! | 3 | start-up failed (port, a node not answering, wrong node, not at the start posture) |
//! | 4 | interrupted (Ctrl-C / SIGTERM / stop flag) |
//! | 5 | link lost: K consecutive lost replies, a transport error, or a node that did not acknowledge the final Disable |
//! | 6 | a node reported a fault (watchdog, e-stop, over-current, driver) or refused a set-point |
//! | 7 | unsafe command refused (non-finite or out-of-limit) or a joint outside its limits |
//! | 8 | the IK or the controller failed |

use crate::drive::Drive;
use crate::frame::{Address, Frame, MAX_WIRE};
use crate::message::{
    ChannelConfig, Config, Message, MsgType, Nack, NackCode, State, Stats, Status, CHANNELS,
    PROTOCOL_VERSION,
};
use crate::transport::{Link, LinkError, Transport};
use crate::DecoderStats;
use anat_core::control::Controller;
use anat_core::experiment::{Metrics, MetricsAcc, Record};
use anat_core::kinematics::forward_kinematics;
use anat_core::trajectory::Trajectory;
use anat_core::{Data, Ik, Model};
use nalgebra::{SVector, Vector3};
use std::fmt;
use std::string::{String, ToString};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use std::vec::Vec;

/// Largest number of nodes a [`CycleRecord`] lists.
pub const MAX_NODES: usize = 8;

/// Exit code: completed.
pub const EXIT_OK: u8 = 0;
/// Exit code: start-up failed.
pub const EXIT_STARTUP: u8 = 3;
/// Exit code: interrupted.
pub const EXIT_INTERRUPTED: u8 = 4;
/// Exit code: link lost.
pub const EXIT_LINK: u8 = 5;
/// Exit code: a node fault.
pub const EXIT_NODE_FAULT: u8 = 6;
/// Exit code: unsafe command or joint limit.
pub const EXIT_UNSAFE: u8 = 7;
/// Exit code: IK or controller failure.
pub const EXIT_CONTROL: u8 = 8;

/// The joints of one node's channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NodeMap {
    /// The node's address.
    pub address: Address,
    /// Joint index per channel (`None`: unpopulated).
    pub joints: [Option<usize>; CHANNELS],
}

impl NodeMap {
    /// Populated channels.
    pub fn channels(&self) -> u8 {
        self.joints.iter().filter(|j| j.is_some()).count() as u8
    }
}

/// Node maps for nodes with the given channel counts: addresses 1, 2, …,
/// joints assigned in order. `None` if an address would exceed 254.
///
/// ```
/// let m = anat_hw::hwloop::node_maps(&[2, 2, 1]).unwrap();
/// assert_eq!(m[2].joints, [Some(4), None]);
/// ```
pub fn node_maps(channels: &[u8]) -> Option<Vec<NodeMap>> {
    let mut j = 0;
    channels
        .iter()
        .enumerate()
        .map(|(k, &c)| {
            let address = Address::node(u8::try_from(k + 1).ok()?)?;
            let mut joints = [None; CHANNELS];
            for slot in joints.iter_mut().take(usize::from(c)) {
                *slot = Some(j);
                j += 1;
            }
            Some(NodeMap { address, joints })
        })
        .collect()
}

/// When cycles start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pacing {
    /// On absolute deadlines `start + k · period`.
    RealTime,
    /// As fast as the link answers, waiting for every reply (lock-step emulator).
    FreeRun,
}

/// Settings of the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HostConfig {
    /// Control period (1 ms).
    pub period: Duration,
    /// Deadlines or free run.
    pub pacing: Pacing,
    /// Trajectory time to run, s (the run has `round(duration / period) + 1` cycles).
    pub duration: f64,
    /// Node watchdog timeout configured at start-up, ms.
    pub watchdog_ms: u16,
    /// K: consecutive lost replies of one node that stop the run.
    pub max_lost: u32,
    /// Re-sends per missing reply (per cycle) and per start-up/shutdown request.
    pub retries: u32,
    /// How long after the deadline the read phase waits for outstanding replies.
    pub reply_grace: Duration,
    /// Wait for the reply to one retried GetState.
    pub retry_timeout: Duration,
    /// Total time per cycle, after the deadline, that retries may use.
    pub retry_budget: Duration,
    /// Wait for the reply to a start-up or shutdown request.
    pub request_timeout: Duration,
    /// Cut-off of the velocity filter, Hz.
    pub velocity_cutoff_hz: f64,
    /// Stop when a measured position leaves the joint limits by more than this (rad or m).
    pub position_margin: f64,
    /// Largest |q − q_start| per joint accepted at start-up (rad or m).
    pub start_tolerance: f64,
    /// Compensate the one-period age of the state (`q + v · period`).
    pub predict: bool,
    /// Homing by placement: the robot is parked at the start posture, and the
    /// encoder counts read at start-up are taken as that posture (per joint
    /// offset = the start posture's count − the count read). `false`: count 0
    /// is position 0, and a robot away from the start posture is refused.
    pub home_at_start: bool,
    /// The nodes share one return line (a bus): one request in flight at a
    /// time, each reply awaited before the next node's request (module docs).
    /// `false`: every node's request in one write (one link per node, or an
    /// emulator).
    pub shared_line: bool,
    /// With [`HostConfig::shared_line`]: how long a reply is awaited before
    /// the next node's request goes out anyway.
    pub exchange_timeout: Duration,
}

impl HostConfig {
    /// Real-time defaults: 1 kHz, watchdog 50 ms, K = 3, 3 retry rounds,
    /// 200 µs reply grace, 300 µs per round within 700 µs, 100 Hz velocity
    /// filter; no homing; requests in one write (a 2 ms exchange timeout
    /// should [`HostConfig::shared_line`] be set).
    pub fn realtime(duration: f64) -> HostConfig {
        HostConfig {
            period: Duration::from_millis(1),
            pacing: Pacing::RealTime,
            duration,
            watchdog_ms: 50,
            max_lost: 3,
            retries: 3,
            reply_grace: Duration::from_micros(200),
            retry_timeout: Duration::from_micros(300),
            retry_budget: Duration::from_micros(700),
            request_timeout: Duration::from_millis(50),
            velocity_cutoff_hz: 100.0,
            position_margin: 0.05,
            start_tolerance: 0.05,
            predict: true,
            home_at_start: false,
            shared_line: false,
            exchange_timeout: Duration::from_millis(2),
        }
    }

    /// Free-run defaults for a lock-step emulator: as [`HostConfig::realtime`]
    /// but no deadlines, replies (and shared-line exchanges) awaited up to
    /// 100 ms, watchdog 1 s (a free
    /// run on a loaded machine may pause).
    pub fn free_run(duration: f64) -> HostConfig {
        HostConfig {
            pacing: Pacing::FreeRun,
            watchdog_ms: 1000,
            reply_grace: Duration::from_millis(100),
            retry_timeout: Duration::from_millis(100),
            retry_budget: Duration::from_millis(400),
            request_timeout: Duration::from_millis(200),
            exchange_timeout: Duration::from_millis(100),
            ..HostConfig::realtime(duration)
        }
    }
}

/// Why the run ended.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum StopReason {
    /// The trajectory (or `duration`) is done.
    Completed,
    /// The stop flag was set.
    Interrupted {
        /// Cycle at which it was seen.
        cycle: u64,
    },
    /// Start-up failed.
    Startup(String),
    /// K consecutive lost replies from a node.
    LinkLost {
        /// The node.
        node: u8,
        /// Consecutive lost replies.
        lost: u32,
        /// Cycle at which the run stopped.
        cycle: u64,
        /// Last cycle with a good reply from that node.
        last_reply_cycle: Option<u64>,
    },
    /// The transport failed.
    Transport {
        /// The error.
        error: String,
        /// Cycle at which the run stopped.
        cycle: u64,
        /// Last cycle with good replies from every node.
        last_reply_cycle: Option<u64>,
    },
    /// A node reported a fault (State, or Nack FaultLatched) or is no
    /// longer enabled.
    NodeFault {
        /// The node.
        node: u8,
        /// Its status (only the low byte after a Nack FaultLatched).
        status: Status,
        /// Cycle.
        cycle: u64,
    },
    /// A node refused a set-point.
    NodeRefused {
        /// The node.
        node: u8,
        /// Its Nack.
        nack: Nack,
        /// Cycle.
        cycle: u64,
    },
    /// A command that must not be sent.
    UnsafeCommand {
        /// Joint.
        joint: usize,
        /// What was wrong.
        what: &'static str,
        /// The value.
        value: f64,
        /// Cycle.
        cycle: u64,
    },
    /// A measured position outside the joint limits.
    JointLimit {
        /// Joint.
        joint: usize,
        /// Position.
        position: f64,
        /// Cycle.
        cycle: u64,
    },
    /// The IK or the controller failed.
    Control {
        /// The error.
        error: anat_core::Error,
        /// Cycle.
        cycle: u64,
    },
}

impl StopReason {
    /// The process exit code (module docs).
    pub fn exit_code(&self) -> u8 {
        match self {
            StopReason::Completed => EXIT_OK,
            StopReason::Startup(_) => EXIT_STARTUP,
            StopReason::Interrupted { .. } => EXIT_INTERRUPTED,
            StopReason::LinkLost { .. } | StopReason::Transport { .. } => EXIT_LINK,
            StopReason::NodeFault { .. } | StopReason::NodeRefused { .. } => EXIT_NODE_FAULT,
            StopReason::UnsafeCommand { .. } | StopReason::JointLimit { .. } => EXIT_UNSAFE,
            StopReason::Control { .. } => EXIT_CONTROL,
        }
    }
}

fn last(c: &Option<u64>) -> String {
    c.map_or("none".to_string(), |c| c.to_string())
}

impl fmt::Display for StopReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StopReason::Completed => write!(f, "completed"),
            StopReason::Interrupted { cycle } => write!(f, "interrupted at cycle {cycle}"),
            StopReason::Startup(s) => write!(f, "start-up failed: {s}"),
            StopReason::LinkLost {
                node,
                lost,
                cycle,
                last_reply_cycle,
            } => write!(
                f,
                "link lost: no reply from node {node} in {lost} consecutive cycles \
                 (last good reply in cycle {}, stopped in cycle {cycle})",
                last(last_reply_cycle)
            ),
            StopReason::Transport {
                error,
                cycle,
                last_reply_cycle,
            } => write!(
                f,
                "link lost: {error} (last good replies in cycle {}, stopped in cycle {cycle})",
                last(last_reply_cycle)
            ),
            StopReason::NodeFault {
                node,
                status,
                cycle,
            } => write!(
                f,
                "node {node} fault at cycle {cycle}: status 0x{:04X} ({})",
                status.0,
                status_names(*status)
            ),
            StopReason::NodeRefused { node, nack, cycle } => write!(
                f,
                "node {node} refused the set-point at cycle {cycle}: {} (arg {})",
                nack.code.name(),
                nack.arg
            ),
            StopReason::UnsafeCommand {
                joint,
                what,
                value,
                cycle,
            } => write!(
                f,
                "unsafe command refused at cycle {cycle}: joint {} {what} ({value})",
                joint + 1
            ),
            StopReason::JointLimit {
                joint,
                position,
                cycle,
            } => write!(
                f,
                "joint {} outside its limits at cycle {cycle}: {position}",
                joint + 1
            ),
            StopReason::Control { error, cycle } => {
                write!(f, "IK/controller failed at cycle {cycle}: {error}")
            }
        }
    }
}

/// Names of the set bits of a status word.
pub fn status_names(s: Status) -> String {
    const NAMES: [(u16, &str); 10] = [
        (Status::ENABLED, "ENABLED"),
        (Status::FAULT, "FAULT"),
        (Status::FAULT_WATCHDOG, "FAULT_WATCHDOG"),
        (Status::FAULT_ESTOP, "FAULT_ESTOP"),
        (Status::FAULT_OVERCURRENT, "FAULT_OVERCURRENT"),
        (Status::FAULT_DRIVER, "FAULT_DRIVER"),
        (Status::DUTY_LIMITED, "DUTY_LIMITED"),
        (Status::ENCODER_WARN, "ENCODER_WARN"),
        (Status::CURRENT_MODE, "CURRENT_MODE"),
        (Status::RX_ERROR, "RX_ERROR"),
    ];
    let v: Vec<&str> = NAMES
        .iter()
        .filter(|(b, _)| s.0 & b != 0)
        .map(|(_, n)| *n)
        .collect();
    if v.is_empty() {
        "disabled".to_string()
    } else {
        v.join("|")
    }
}

/// A histogram of durations with 1 µs bins up to [`Histogram::MAX_US`]
/// (longer ones land in the last bin; the maximum is kept exactly).
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    bins: Vec<u32>,
    count: u64,
    max_us: u64,
    sum_us: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Histogram::new()
    }
}

impl Histogram {
    /// Largest binned value, µs.
    pub const MAX_US: usize = 20_000;

    /// Empty (allocates its bins once).
    pub fn new() -> Histogram {
        Histogram {
            bins: vec![0; Self::MAX_US + 1],
            count: 0,
            max_us: 0,
            sum_us: 0,
        }
    }

    /// Adds one value.
    pub fn push(&mut self, d: Duration) {
        let us = d.as_micros().min(u128::from(u64::MAX)) as u64;
        let i = (us as usize).min(Self::MAX_US);
        if let Some(b) = self.bins.get_mut(i) {
            *b = b.saturating_add(1);
        }
        self.count += 1;
        self.max_us = self.max_us.max(us);
        self.sum_us = self.sum_us.saturating_add(us);
    }

    /// Values added.
    pub fn count(&self) -> u64 {
        self.count
    }

    /// Largest value, µs.
    pub fn max_us(&self) -> u64 {
        self.max_us
    }

    /// Mean, µs.
    pub fn mean_us(&self) -> f64 {
        self.sum_us as f64 / self.count.max(1) as f64
    }

    /// The `p`-quantile (`0..=1`), µs: the smallest bin with at least
    /// `ceil(p · count)` values at or below it.
    pub fn quantile_us(&self, p: f64) -> u64 {
        if self.count == 0 {
            return 0;
        }
        let need = ((p.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut acc = 0u64;
        for (i, &b) in self.bins.iter().enumerate() {
            acc += u64::from(b);
            if acc >= need {
                if i == Self::MAX_US {
                    // The overflow bin: the only exact value there is the maximum.
                    return self.max_us;
                }
                return (i as u64).min(self.max_us);
            }
        }
        self.max_us
    }
}

/// Counters and timing of a run.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LoopStats {
    /// Cycles run.
    pub cycles: u64,
    /// Deadlines found already passed (each skipped cycle counts once).
    pub deadline_misses: u64,
    /// Busy time per cycle: from the wake-up to the end of the send.
    pub cycle_time: Histogram,
    /// Wake-up latency: wake-up time − deadline.
    pub wake_latency: Histogram,
    /// Replies missing when the read phase ended (before retries).
    pub timeouts: u64,
    /// Replies still missing after the retries.
    pub lost: u64,
    /// Requests re-sent (GetState retries in the loop, start-up and shutdown re-sends).
    pub retries: u64,
    /// Good frames that matched no outstanding request (late, duplicated).
    pub unexpected: u64,
    /// Torque commands clamped to the effort limits (joint-cycles).
    pub torque_clamped: u64,
    /// The host decoder's counters (bad CRC, framing, …).
    pub decoder: DecoderStats,
}

impl LoopStats {
    /// Frames the host dropped as bad (every kind).
    pub fn bad_frames(&self) -> u64 {
        self.decoder.errors()
    }
}

impl fmt::Display for LoopStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = &self.cycle_time;
        let w = &self.wake_latency;
        writeln!(
            f,
            "cycles {}  deadline misses {}  cycle time p50 {} us  p99 {} us  max {} us",
            self.cycles,
            self.deadline_misses,
            c.quantile_us(0.5),
            c.quantile_us(0.99),
            c.max_us()
        )?;
        writeln!(
            f,
            "wake-up latency p50 {} us  p99 {} us  max {} us",
            w.quantile_us(0.5),
            w.quantile_us(0.99),
            w.max_us()
        )?;
        let d = &self.decoder;
        write!(
            f,
            "timeouts {}  lost {}  retries {}  unexpected {}  torque clamped {}  \
             rx frames {}  bad CRC {}  framing {}  rejected {}",
            self.timeouts,
            self.lost,
            self.retries,
            self.unexpected,
            self.torque_clamped,
            d.frames,
            d.bad_crc,
            d.cobs + d.too_short + d.overflow,
            d.unknown_type + d.bad_address + d.bad_length + d.bad_value
        )
    }
}

/// One command the host sent in a cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SentCommand {
    /// Node address.
    pub node: u8,
    /// Sequence number.
    pub seq: u8,
    /// Duty per channel.
    pub duty: [i16; CHANNELS],
}

/// Telemetry of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleRecord<const N: usize> {
    /// Cycle index (deadline index in real time).
    pub cycle: u64,
    /// Trajectory time, s.
    pub t: f64,
    /// Wall time since the first cycle, s.
    pub wall: f64,
    /// Measured positions (from the encoders).
    pub q: SVector<f64, N>,
    /// Estimated velocities.
    pub v: SVector<f64, N>,
    /// Desired positions.
    pub q_d: SVector<f64, N>,
    /// Desired velocities.
    pub v_d: SVector<f64, N>,
    /// Tool position from the measured positions.
    pub x: Vector3<f64>,
    /// Desired tool position.
    pub x_d: Vector3<f64>,
    /// Torque sent (after the limits), N·m or N.
    pub tau: SVector<f64, N>,
    /// Duty sent per joint.
    pub duty: [i16; N],
    /// The frames sent.
    pub sent: [SentCommand; MAX_NODES],
    /// Valid entries of `sent`.
    pub sent_len: usize,
    /// Nodes whose reply was lost this cycle.
    pub lost: u32,
    /// Busy time of this cycle up to the send, µs.
    pub busy_us: u32,
    /// Wake-up latency, µs.
    pub late_us: u32,
}

/// What the safe stop achieved.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ShutdownReport {
    /// Nodes that acknowledged the Disable.
    pub disabled: Vec<u8>,
    /// Nodes that did not.
    pub not_acknowledged: Vec<u8>,
    /// The nodes' counters (those that answered GetStats).
    pub node_stats: Vec<(u8, Stats)>,
    /// A transport error met during the stop.
    pub error: Option<String>,
}

/// The result of [`HwLoop::run`].
#[derive(Debug, Clone, PartialEq)]
pub struct RunReport<const N: usize> {
    /// Why it ended.
    pub reason: StopReason,
    /// Counters and timing.
    pub stats: LoopStats,
    /// Tracking metrics from the *measured* positions.
    pub metrics: Metrics<N>,
    /// The safe stop.
    pub shutdown: ShutdownReport,
    /// The encoder offsets set at start-up ([`HostConfig::home_at_start`]).
    pub homing: Option<Homing<N>>,
}

/// What homing by placement ([`HostConfig::home_at_start`]) did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Homing<const N: usize> {
    /// Per joint: the encoder count the node reported at start-up.
    pub raw: [i32; N],
    /// Per joint: the offset added to it, counts (position = (raw + offset) / counts per unit).
    pub offset: [i64; N],
}

impl<const N: usize> RunReport<N> {
    /// The exit code: the reason's, or [`EXIT_LINK`] when a completed run
    /// could not disable every node.
    pub fn exit_code(&self) -> u8 {
        match self.reason {
            StopReason::Completed if !self.shutdown.not_acknowledged.is_empty() => EXIT_LINK,
            _ => self.reason.exit_code(),
        }
    }
}

/// The loop (module docs).
pub struct HwLoop<'m, T: Transport, const N: usize> {
    link: Link<T>,
    model: &'m Model<N>,
    drives: [Drive; N],
    nodes: Vec<NodeMap>,
    cfg: HostConfig,
    q_start: SVector<f64, N>,
    seq: u8,
    stats: LoopStats,
    outstanding: Vec<Option<u8>>,
    fresh: Vec<Option<State>>,
    last_ts: Vec<Option<u32>>,
    lost_run: Vec<u32>,
    last_reply: Vec<Option<u64>>,
    raw: [i32; N],
    counts: [i64; N],
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    data: Data<N>,
    homing: Option<Homing<N>>,
    /// Shared line: the last request whose reply has not come yet (node
    /// index, seq, when its reply is surely over).
    pending: Option<(usize, u8, Instant)>,
}

impl<T: Transport, const N: usize> fmt::Debug for HwLoop<'_, T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HwLoop")
            .field("nodes", &self.nodes)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

enum Read {
    Frame(Frame),
    /// A dropped candidate of this many encoded bytes.
    Bad(u64),
    Timeout,
}

/// Encoded length (without the delimiter) of a State reply: a candidate of
/// this length that fails to decode is taken as a corrupted reply.
const STATE_ENCODED: u64 = MsgType::State.wire_len() as u64 - 1;

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The deadline of cycle `k`.
fn at(start: Instant, period: Duration, k: u64) -> Instant {
    let ns = u64::try_from(period.as_nanos()).unwrap_or(u64::MAX);
    start + Duration::from_nanos(ns.saturating_mul(k))
}

impl<'m, T: Transport, const N: usize> HwLoop<'m, T, N> {
    /// A loop over `transport` for `model` with `drives`, nodes per `nodes`
    /// (every joint on exactly one channel), expecting the robot at `q_start`.
    pub fn new(
        transport: T,
        model: &'m Model<N>,
        drives: [Drive; N],
        nodes: Vec<NodeMap>,
        cfg: HostConfig,
        q_start: SVector<f64, N>,
    ) -> Result<Self, String> {
        let mut hits = [0usize; N];
        for m in &nodes {
            for j in m.joints.iter().flatten() {
                match hits.get_mut(*j) {
                    Some(h) => *h += 1,
                    None => return Err(format!("joint index {j} out of range (model has {N})")),
                }
            }
        }
        if hits.iter().any(|&h| h != 1) {
            return Err(format!(
                "every joint must be on exactly one node channel (per joint: {hits:?})"
            ));
        }
        if nodes.len() > MAX_NODES {
            return Err(format!("at most {MAX_NODES} nodes"));
        }
        if !(cfg.period > Duration::ZERO && cfg.duration.is_finite() && cfg.duration >= 0.0) {
            return Err("period must be > 0 and duration finite and >= 0".into());
        }
        let n = nodes.len();
        Ok(HwLoop {
            link: Link::new(transport),
            data: Data::new(model),
            model,
            drives,
            nodes,
            cfg,
            q_start,
            seq: 0,
            stats: LoopStats::default(),
            outstanding: vec![None; n],
            fresh: vec![None; n],
            last_ts: vec![None; n],
            lost_run: vec![0; n],
            last_reply: vec![None; n],
            raw: [0; N],
            counts: [0; N],
            q: SVector::zeros(),
            v: SVector::zeros(),
            homing: None,
            pending: None,
        })
    }

    /// The transport.
    pub fn transport_mut(&mut self) -> &mut T {
        self.link.transport_mut()
    }

    fn next_seq(&mut self) -> u8 {
        self.seq = self.seq.wrapping_add(1);
        self.seq
    }

    fn read(&mut self, timeout: Duration) -> Result<Read, String> {
        let before = *self.link.decoder().stats();
        match self.link.recv_any(timeout) {
            Ok(Some(Ok(f))) => Ok(Read::Frame(f)),
            Ok(Some(Err(_))) => {
                // Bytes since the last candidate: idle zeros, this one, its delimiter.
                let after = self.link.decoder().stats();
                let len = (after.bytes - before.bytes)
                    .saturating_sub(after.empty - before.empty)
                    .saturating_sub(1);
                Ok(Read::Bad(len))
            }
            Ok(None) => Ok(Read::Timeout),
            Err(LinkError::Transport(e)) => Err(e.to_string()),
            Err(e) => Err(e.to_string()),
        }
    }

    fn write(&mut self, bytes: &[u8]) -> Result<(), String> {
        self.link
            .transport_mut()
            .write_all(bytes)
            .map_err(|e| e.to_string())
    }

    fn send_frames(&mut self, frames: &[Frame]) -> Result<(), String> {
        let mut buf = [0u8; 1 + MAX_NODES * 2 * MAX_WIRE];
        let mut n = 1;
        for f in frames {
            let out = buf.get_mut(n..).unwrap_or(&mut []);
            n += f.encode(out).map_err(|e| e.to_string())?;
        }
        self.write(buf.get(..n).unwrap_or(&[]))
    }

    /// Shared line: sends `frame` to node `k` (making it outstanding with
    /// the frame's seq) and, with `wait`, collects until its reply is in or
    /// `until`.
    fn exchange(
        &mut self,
        k: usize,
        frame: &Frame,
        wait: bool,
        until: Instant,
        cycle: u64,
    ) -> Result<Option<StopReason>, String> {
        if let Some(r) = self.settle(Some(k), cycle)? {
            return Ok(Some(r));
        }
        self.outstanding[k] = Some(frame.seq);
        self.send_frames(core::slice::from_ref(frame))?;
        self.pending = Some((k, frame.seq, Instant::now() + self.cfg.exchange_timeout));
        if wait {
            return self.collect(until, cycle, Some(k));
        }
        Ok(None)
    }

    /// Shared line: before a request to node `next` (`None`: any node), waits
    /// until the reply to the last unanswered request is in or surely over
    /// (a node's own replies never overlap, so none for the same node). A
    /// reply that comes meanwhile is taken as the node's state.
    fn settle(&mut self, next: Option<usize>, cycle: u64) -> Result<Option<StopReason>, String> {
        let Some((k, seq, quiet)) = self.pending else {
            return Ok(None);
        };
        if next == Some(k) {
            return Ok(None);
        }
        if Instant::now() < quiet {
            let was = self.outstanding[k];
            self.outstanding[k] = Some(seq);
            let r = self.collect(quiet, cycle, Some(k))?;
            if self.outstanding[k].is_some() {
                self.outstanding[k] = was;
            }
            if r.is_some() {
                return Ok(r);
            }
        }
        self.pending = None;
        Ok(None)
    }

    /// One request with its retries; returns the matching reply (`None`
    /// after every try timed out).
    fn request(&mut self, node: Address, msg: Message) -> Result<Option<Message>, String> {
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.stats.retries += 1;
            }
            let seq = self.next_seq();
            self.send_frames(&[Frame::new(node, seq, msg)])?;
            let until = Instant::now() + self.cfg.request_timeout;
            loop {
                let left = until.saturating_duration_since(Instant::now());
                match self.read(left)? {
                    Read::Frame(f) if f.address == node && f.seq == seq => {
                        return Ok(Some(f.message))
                    }
                    Read::Frame(_) => self.stats.unexpected += 1,
                    Read::Bad(_) => {}
                    Read::Timeout => break,
                }
                if left.is_zero() {
                    break;
                }
            }
        }
        Ok(None)
    }

    fn expect_ack(&mut self, k: usize, msg: Message) -> Result<(), String> {
        let node = self.nodes[k].address;
        let t = msg.msg_type();
        match self.request(node, msg)? {
            Some(Message::Ack { request }) if request == t => Ok(()),
            Some(Message::Nack(n)) => Err(format!(
                "node {} refused {}: {} (arg {})",
                node.get(),
                t.name(),
                n.code.name(),
                n.arg
            )),
            Some(other) => Err(unexpected(node, t, &other)),
            None => Err(self.no_answer(node, t)),
        }
    }

    fn no_answer(&self, node: Address, t: MsgType) -> String {
        format!(
            "node {} does not answer {} ({} tries of {} ms)",
            node.get(),
            t.name(),
            self.cfg.retries + 1,
            self.cfg.request_timeout.as_millis()
        )
    }

    fn config_of(&self, k: usize) -> Config {
        let mut c = Config {
            watchdog_ms: self.cfg.watchdog_ms,
            ..Config::default()
        };
        for (ch, j) in self.nodes[k].joints.iter().enumerate() {
            c.channels[ch] = match j {
                Some(j) => self.drives[*j].channel_config(),
                None => ChannelConfig {
                    duty_limit: 0,
                    current_limit_ma: 0,
                    counts_per_rev: 0,
                },
            };
        }
        c
    }

    /// Start-up (module docs), up to and excluding Enable.
    fn startup(&mut self) -> Result<(), String> {
        self.write(&[0])?;
        // Drop whatever was waiting on the line.
        while !matches!(self.read(Duration::ZERO)?, Read::Timeout) {}
        for k in 0..self.nodes.len() {
            let node = self.nodes[k].address;
            match self.request(node, Message::Ping)? {
                Some(Message::Pong(p)) => {
                    if p.protocol_version != PROTOCOL_VERSION {
                        return Err(format!(
                            "node {} speaks protocol {}, expected {PROTOCOL_VERSION}",
                            node.get(),
                            p.protocol_version
                        ));
                    }
                    if p.channels != self.nodes[k].channels() {
                        return Err(format!(
                            "node {} has {} channels, expected {}",
                            node.get(),
                            p.channels,
                            self.nodes[k].channels()
                        ));
                    }
                }
                Some(m) => return Err(unexpected(node, MsgType::Ping, &m)),
                None => return Err(self.no_answer(node, MsgType::Ping)),
            }
        }
        for k in 0..self.nodes.len() {
            self.expect_ack(k, Message::Disable)?;
            let c = self.config_of(k);
            self.expect_ack(k, Message::Configure(c))?;
        }
        for k in 0..self.nodes.len() {
            let node = self.nodes[k].address;
            match self.request(node, Message::GetState)? {
                Some(Message::State(s)) => {
                    self.absorb(k, &s, true);
                }
                Some(m) => return Err(unexpected(node, MsgType::GetState, &m)),
                None => return Err(self.no_answer(node, MsgType::GetState)),
            }
        }
        if self.cfg.home_at_start {
            let mut h = Homing {
                raw: self.raw,
                offset: [0; N],
            };
            for j in 0..N {
                let d = &self.drives[j];
                let offset = d.counts(self.q_start[j]) - self.counts[j];
                self.counts[j] += offset;
                self.q[j] = d.position(self.counts[j]);
                h.offset[j] = offset;
            }
            self.homing = Some(h);
        }
        for j in 0..N {
            let d = (self.q[j] - self.q_start[j]).abs();
            if d > self.cfg.start_tolerance {
                return Err(format!(
                    "joint {} is at {:.4}, {:.4} from the start posture {:.4} \
                     (tolerance {}; are the encoders homed?)",
                    j + 1,
                    self.q[j],
                    d,
                    self.q_start[j],
                    self.cfg.start_tolerance
                ));
            }
        }
        Ok(())
    }

    /// Takes node `k`'s state: encoder counts → positions, velocity filter.
    fn absorb(&mut self, k: usize, s: &State, initial: bool) {
        let dt = match (initial, self.last_ts[k]) {
            (false, Some(t0)) => f64::from(s.timestamp_us.wrapping_sub(t0)) * 1e-6,
            _ => 0.0,
        };
        self.last_ts[k] = Some(s.timestamp_us);
        let fc = self.cfg.velocity_cutoff_hz;
        for (ch, j) in self.nodes[k].joints.iter().enumerate() {
            let Some(j) = *j else { continue };
            let raw = s.channels[ch].encoder;
            if initial {
                self.counts[j] = i64::from(raw);
            } else {
                self.counts[j] += i64::from(raw.wrapping_sub(self.raw[j]));
            }
            self.raw[j] = raw;
            let q = self.drives[j].position(self.counts[j]);
            if initial {
                self.q[j] = q;
                self.v[j] = 0.0;
            } else if dt > 0.0 {
                let v_raw = (q - self.q[j]) / dt;
                let alpha = dt / (dt + 1.0 / (core::f64::consts::TAU * fc));
                self.v[j] += (v_raw - self.v[j]) * alpha;
                self.q[j] = q;
            }
        }
    }

    /// Reads replies until every outstanding one is in (with `only`: node
    /// `only`'s), or as many candidates as there were outstanding replies
    /// arrived (a bad candidate of a State reply's length is a corrupted
    /// reply: waiting longer for it is pointless), or `until` passes.
    fn collect(
        &mut self,
        until: Instant,
        cycle: u64,
        only: Option<usize>,
    ) -> Result<Option<StopReason>, String> {
        let missing = |o: &[Option<u8>]| match only {
            Some(k) => usize::from(o.get(k).is_some_and(Option::is_some)),
            None => o.iter().filter(|o| o.is_some()).count(),
        };
        let expected = missing(&self.outstanding);
        let mut bad = 0;
        while missing(&self.outstanding) > 0 {
            let left_replies = missing(&self.outstanding);
            if bad > 0 && bad + (expected - left_replies) >= expected {
                break;
            }
            let left = until.saturating_duration_since(Instant::now());
            match self.read(left)? {
                Read::Frame(f) => {
                    let k = self.nodes.iter().position(|m| m.address == f.address);
                    let matched = k.filter(|&k| self.outstanding[k] == Some(f.seq));
                    let Some(k) = matched else {
                        self.stats.unexpected += 1;
                        continue;
                    };
                    self.outstanding[k] = None;
                    if self
                        .pending
                        .is_some_and(|(p, seq, _)| p == k && seq == f.seq)
                    {
                        self.pending = None;
                    }
                    match f.message {
                        Message::State(s) => self.fresh[k] = Some(s),
                        Message::Nack(nack) if nack.code == NackCode::FaultLatched => {
                            return Ok(Some(StopReason::NodeFault {
                                node: f.address.get(),
                                status: Status(u16::from(nack.arg)),
                                cycle,
                            }))
                        }
                        Message::Nack(nack) => {
                            return Ok(Some(StopReason::NodeRefused {
                                node: f.address.get(),
                                nack,
                                cycle,
                            }))
                        }
                        _ => self.stats.unexpected += 1,
                    }
                }
                // A corrupted reply (not garbage of another length).
                Read::Bad(len) if len == STATE_ENCODED => bad += 1,
                Read::Bad(_) => {}
                Read::Timeout => break,
            }
            if left.is_zero() {
                break;
            }
        }
        Ok(None)
    }

    /// The read phase of cycle `k` (module docs, step 1).
    fn read_states(&mut self, deadline: Instant, cycle: u64) -> Result<Option<StopReason>, String> {
        let mut grace_end = deadline + self.cfg.reply_grace;
        if let Some((k, seq, quiet)) = self.pending {
            // Shared line: the last request of the previous cycle went out
            // late in it; its reply is not overdue before `quiet`.
            if self.outstanding.get(k) == Some(&Some(seq)) {
                grace_end = grace_end.max(quiet);
            }
        }
        if let Some(r) = self.collect(grace_end, cycle, None)? {
            return Ok(Some(r));
        }
        let budget_end = grace_end + self.cfg.retry_budget.saturating_sub(self.cfg.reply_grace);
        let missing = self.outstanding.iter().filter(|o| o.is_some()).count() as u64;
        self.stats.timeouts += missing;
        // Rounds of GetState to every node still missing, in one write each.
        for _ in 0..self.cfg.retries {
            let now = Instant::now();
            if now >= budget_end || self.outstanding.iter().all(Option::is_none) {
                break;
            }
            let until = (now + self.cfg.retry_timeout).min(budget_end);
            if self.cfg.shared_line {
                // One at a time, each reply awaited (module docs).
                for k in 0..self.nodes.len() {
                    if self.outstanding[k].is_none() {
                        continue;
                    }
                    let seq = self.next_seq();
                    let f = Frame::new(self.nodes[k].address, seq, Message::GetState);
                    self.stats.retries += 1;
                    let end = (Instant::now() + self.cfg.retry_timeout).min(budget_end);
                    if let Some(r) = self.exchange(k, &f, true, end, cycle)? {
                        return Ok(Some(r));
                    }
                }
                continue;
            }
            let mut frames = [Frame::new(Address::BROADCAST, 0, Message::Ping); MAX_NODES];
            let mut n = 0;
            for k in 0..self.nodes.len() {
                if self.outstanding[k].is_some() {
                    let seq = self.next_seq();
                    self.outstanding[k] = Some(seq);
                    frames[n] = Frame::new(self.nodes[k].address, seq, Message::GetState);
                    n += 1;
                }
            }
            self.stats.retries += n as u64;
            self.send_frames(frames.get(..n).unwrap_or(&[]))?;
            if let Some(r) = self.collect(until, cycle, None)? {
                return Ok(Some(r));
            }
        }
        Ok(None)
    }

    fn gate(&self, j: usize, tau: f64, duty: i16, cycle: u64) -> Option<StopReason> {
        let lim = i32::from(self.drives[j].duty_limit.min(32767));
        if !tau.is_finite() {
            return Some(StopReason::UnsafeCommand {
                joint: j,
                what: "torque is not finite",
                value: tau,
                cycle,
            });
        }
        let effort = self.model.limits()[j].effort;
        if tau.abs() > effort {
            return Some(StopReason::UnsafeCommand {
                joint: j,
                what: "torque beyond the effort limit",
                value: tau,
                cycle,
            });
        }
        if i32::from(duty).abs() > lim {
            return Some(StopReason::UnsafeCommand {
                joint: j,
                what: "duty beyond the duty limit",
                value: f64::from(duty),
                cycle,
            });
        }
        None
    }

    /// Runs: start-up, enable, the cycles, the safe stop. `telemetry` sees
    /// every cycle after its send (keep it short: it runs inside the cycle).
    pub fn run<Tr: Trajectory + ?Sized>(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        ik: &mut Ik<N>,
        traj: &Tr,
        stop: &AtomicBool,
        telemetry: &mut dyn FnMut(&CycleRecord<N>),
    ) -> RunReport<N> {
        let mut acc = MetricsAcc::default();
        let reason = match self.startup() {
            Err(e) => StopReason::Startup(e),
            Ok(()) => match self.enable_all() {
                Err(e) => StopReason::Startup(e),
                Ok(()) => self.cycles(ctrl, ik, traj, stop, telemetry, &mut acc),
            },
        };
        let shutdown = self.shutdown();
        self.stats.decoder = *self.link.decoder().stats();
        RunReport {
            reason,
            stats: self.stats.clone(),
            metrics: acc.finish(),
            shutdown,
            homing: self.homing,
        }
    }

    fn enable_all(&mut self) -> Result<(), String> {
        for k in 0..self.nodes.len() {
            self.expect_ack(k, Message::Enable)?;
        }
        Ok(())
    }

    #[allow(clippy::too_many_arguments)]
    fn cycles<Tr: Trajectory + ?Sized>(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        ik: &mut Ik<N>,
        traj: &Tr,
        stop: &AtomicBool,
        telemetry: &mut dyn FnMut(&CycleRecord<N>),
        acc: &mut MetricsAcc<N>,
    ) -> StopReason {
        let period = self.cfg.period;
        let dt = secs(period);
        let n_cycles = (self.cfg.duration / dt).round() as u64 + 1;
        let start = Instant::now();
        let mut k: u64 = 0;
        let mut last_all = Some(0u64);
        loop {
            if stop.load(Ordering::Relaxed) {
                return StopReason::Interrupted { cycle: k };
            }
            if k >= n_cycles {
                return StopReason::Completed;
            }
            // Pacing.
            let (wake, deadline) = match self.cfg.pacing {
                Pacing::RealTime => {
                    let mut deadline = at(start, period, k);
                    let now = Instant::now();
                    if now < deadline {
                        std::thread::sleep(deadline - now);
                    }
                    let wake = Instant::now();
                    let late = wake.saturating_duration_since(deadline);
                    if late >= period {
                        // Missed: skip to the current period, never catch up in a burst.
                        let skip = (late.as_nanos() / period.as_nanos()) as u64;
                        self.stats.deadline_misses += skip;
                        for s in 0..skip.min(1000) {
                            // Keep the reference continuous (IK state only).
                            let t = (k + s) as f64 * dt;
                            if let Err(error) = ik.step(self.model, &traj.sample(t), dt) {
                                return StopReason::Control { error, cycle: k };
                            }
                        }
                        k += skip;
                        if k >= n_cycles {
                            return StopReason::Completed;
                        }
                        deadline = at(start, period, k);
                    }
                    (wake, deadline)
                }
                Pacing::FreeRun => {
                    let now = Instant::now();
                    (now, now)
                }
            };
            self.stats
                .wake_latency
                .push(wake.saturating_duration_since(deadline));
            // 1. Read states.
            // (`fresh` holds the replies that came in since the last cycle
            // took them: on a shared line, most arrive during the send phase.)
            match self.read_states(deadline, k) {
                Err(error) => {
                    return StopReason::Transport {
                        error,
                        cycle: k,
                        last_reply_cycle: last_all,
                    }
                }
                Ok(Some(r)) => return r,
                Ok(None) => {}
            }
            let mut lost_now = 0;
            let mut all = true;
            for i in 0..self.nodes.len() {
                let node = self.nodes[i].address.get();
                if self.outstanding[i].take().is_some() {
                    all = false;
                    lost_now += 1;
                    self.stats.lost += 1;
                    self.lost_run[i] += 1;
                    if self.lost_run[i] >= self.cfg.max_lost {
                        return StopReason::LinkLost {
                            node,
                            lost: self.lost_run[i],
                            cycle: k,
                            last_reply_cycle: self.last_reply[i],
                        };
                    }
                    continue;
                }
                let Some(s) = self.fresh[i].take() else {
                    continue;
                };
                self.lost_run[i] = 0;
                self.last_reply[i] = Some(k);
                if s.status.has(Status::FAULT) || !s.status.has(Status::ENABLED) {
                    return StopReason::NodeFault {
                        node,
                        status: s.status,
                        cycle: k,
                    };
                }
                // 2. Positions and velocities.
                self.absorb(i, &s, false);
            }
            if all {
                last_all = Some(k);
            }
            for j in 0..N {
                let l = &self.model.limits()[j];
                let q = self.q[j];
                let m = self.cfg.position_margin;
                if !(q >= l.lower - m && q <= l.upper + m) {
                    return StopReason::JointLimit {
                        joint: j,
                        position: q,
                        cycle: k,
                    };
                }
            }
            // 3. Desired sample.
            let t = k as f64 * dt;
            let xs = traj.sample(t);
            let js = match ik.step(self.model, &xs, dt) {
                Ok(js) => js,
                Err(error) => return StopReason::Control { error, cycle: k },
            };
            // 4. Controller.
            let q_ctrl = if self.cfg.predict {
                self.q + self.v * dt
            } else {
                self.q
            };
            let out = match ctrl.update(&q_ctrl, &self.v, &js.q, &js.v, &js.a) {
                Ok(o) => o,
                Err(error) => return StopReason::Control { error, cycle: k },
            };
            // 5.–7. Torque limits, torque → duty, gate.
            let mut tau = out.tau;
            let mut duty = [0i16; N];
            for j in 0..N {
                if !tau[j].is_finite() {
                    return StopReason::UnsafeCommand {
                        joint: j,
                        what: "torque is not finite",
                        value: tau[j],
                        cycle: k,
                    };
                }
                let effort = self.model.limits()[j].effort;
                if tau[j].abs() > effort {
                    self.stats.torque_clamped += 1;
                    tau[j] = tau[j].clamp(-effort, effort);
                }
                let d = &self.drives[j];
                let lim = d.duty_limit.min(32767) as i16;
                duty[j] = d.motor.duty_for_torque(tau[j], self.v[j]).clamp(-lim, lim);
                if let Some(r) = self.gate(j, tau[j], duty[j], k) {
                    return r;
                }
            }
            // 8. Send.
            let mut frames = [Frame::new(Address::BROADCAST, 0, Message::Ping); MAX_NODES];
            let mut sent = [SentCommand::default(); MAX_NODES];
            for i in 0..self.nodes.len() {
                let mut d = [0i16; CHANNELS];
                for (ch, j) in self.nodes[i].joints.iter().enumerate() {
                    if let Some(j) = j {
                        d[ch] = duty[*j];
                    }
                }
                let seq = self.next_seq();
                let node = self.nodes[i].address;
                frames[i] = Frame::new(node, seq, Message::SetDuty { duty: d });
                sent[i] = SentCommand {
                    node: node.get(),
                    seq,
                    duty: d,
                };
                self.outstanding[i] = Some(seq);
            }
            let n = self.nodes.len();
            if self.cfg.shared_line {
                // One request in flight at a time; the last reply is read at
                // the next deadline.
                for (i, f) in frames.iter().enumerate().take(n) {
                    let until = Instant::now() + self.cfg.exchange_timeout;
                    match self.exchange(i, f, i + 1 < n, until, k) {
                        Ok(None) => {}
                        Ok(Some(r)) => return r,
                        Err(error) => {
                            return StopReason::Transport {
                                error,
                                cycle: k,
                                last_reply_cycle: last_all,
                            }
                        }
                    }
                }
            } else if let Err(error) = self.send_frames(frames.get(..n).unwrap_or(&[])) {
                return StopReason::Transport {
                    error,
                    cycle: k,
                    last_reply_cycle: last_all,
                };
            }
            let busy = wake.elapsed();
            self.stats.cycle_time.push(busy);
            self.stats.cycles += 1;
            forward_kinematics(self.model, &mut self.data, &self.q);
            let x = self.data.o_m_tip.trans;
            let rec = Record {
                t,
                q: self.q,
                v: self.v,
                q_d: js.q,
                v_d: js.v,
                a_d: js.a,
                x,
                x_d: xs.x,
                tau,
                sliding: out.sliding,
            };
            acc.push(&rec, ik.status().position_error);
            telemetry(&CycleRecord {
                cycle: k,
                t,
                wall: secs(wake.saturating_duration_since(start)),
                q: self.q,
                v: self.v,
                q_d: js.q,
                v_d: js.v,
                x,
                x_d: xs.x,
                tau,
                duty,
                sent,
                sent_len: n,
                lost: lost_now,
                busy_us: busy.as_micros().min(u128::from(u32::MAX)) as u32,
                late_us: wake
                    .saturating_duration_since(deadline)
                    .as_micros()
                    .min(u128::from(u32::MAX)) as u32,
            });
            k += 1;
        }
    }

    /// The safe stop: PWM off on every node (module docs).
    fn shutdown(&mut self) -> ShutdownReport {
        let mut rep = ShutdownReport::default();
        // A reply still on a shared line would collide with the Disables' Acks.
        if let Err(e) = self.settle(None, 0) {
            rep.error = Some(e);
        }
        self.outstanding.iter_mut().for_each(|o| *o = None);
        for _ in 0..2 {
            let seq = self.next_seq();
            if let Err(e) =
                self.send_frames(&[Frame::new(Address::BROADCAST, seq, Message::Disable)])
            {
                rep.error = Some(e);
            }
        }
        if rep.error.is_some() {
            rep.not_acknowledged = self.nodes.iter().map(|m| m.address.get()).collect();
            return rep;
        }
        for k in 0..self.nodes.len() {
            let node = self.nodes[k].address.get();
            match self.expect_ack(k, Message::Disable) {
                Ok(()) => rep.disabled.push(node),
                Err(e) => {
                    rep.not_acknowledged.push(node);
                    if rep.error.is_none() && !e.contains("does not answer") {
                        rep.error = Some(e);
                    }
                }
            }
        }
        let saved = self.cfg.retries;
        self.cfg.retries = 0;
        for k in 0..self.nodes.len() {
            let node = self.nodes[k].address;
            if rep.not_acknowledged.contains(&node.get()) {
                continue;
            }
            if let Ok(Some(Message::Stats(s))) = self.request(node, Message::GetStats) {
                rep.node_stats.push((node.get(), s));
            }
        }
        self.cfg.retries = saved;
        rep
    }
}

/// Asks for `SCHED_FIFO` at `priority` (1–99) for the calling thread. Needs
/// `CAP_SYS_NICE` (root, or an `rtprio` limit); the error says why it failed,
/// and the caller goes on without.
#[cfg(target_os = "linux")]
pub fn set_realtime_priority(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: a plain syscall on the calling thread with a valid parameter block.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Locks the process's memory (`mlockall`, current and future pages) so that
/// no page fault stalls a cycle.
#[cfg(target_os = "linux")]
pub fn lock_memory() -> std::io::Result<()> {
    // SAFETY: no pointers involved.
    let r = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// Real-time priority is only implemented on Linux.
#[cfg(not(target_os = "linux"))]
pub fn set_realtime_priority(_priority: i32) -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "SCHED_FIFO is only implemented on Linux",
    ))
}

/// Memory locking is only implemented on Linux.
#[cfg(not(target_os = "linux"))]
pub fn lock_memory() -> std::io::Result<()> {
    Err(std::io::Error::new(
        std::io::ErrorKind::Unsupported,
        "mlockall is only implemented on Linux",
    ))
}

/// "node N answered REQUEST with REPLY": a reply of the wrong type.
fn unexpected(node: Address, request: MsgType, reply: &Message) -> String {
    format!(
        "node {} answered {} with {}",
        node.get(),
        request.name(),
        reply.msg_type().name()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles() {
        let mut h = Histogram::new();
        for us in 1..=100u64 {
            h.push(Duration::from_micros(us));
        }
        assert_eq!(h.quantile_us(0.5), 50);
        assert_eq!(h.quantile_us(0.99), 99);
        assert_eq!(h.quantile_us(1.0), 100);
        h.push(Duration::from_secs(1));
        assert_eq!(h.max_us(), 1_000_000);
        assert_eq!(h.quantile_us(1.0), 1_000_000);
    }

    #[test]
    fn exit_codes_are_distinct() {
        let codes = [
            EXIT_OK,
            EXIT_STARTUP,
            EXIT_INTERRUPTED,
            EXIT_LINK,
            EXIT_NODE_FAULT,
            EXIT_UNSAFE,
            EXIT_CONTROL,
        ];
        for (i, a) in codes.iter().enumerate() {
            for b in &codes[i + 1..] {
                assert_ne!(a, b);
            }
        }
        assert!(
            !codes.contains(&1) && !codes.contains(&2),
            "1, 2: generic and usage"
        );
    }

    #[test]
    fn node_maps_cover_joints_in_order() {
        let m = node_maps(&[2, 1, 2]).unwrap();
        assert_eq!(m[0].joints, [Some(0), Some(1)]);
        assert_eq!(m[1].joints, [Some(2), None]);
        assert_eq!(m[2].joints, [Some(3), Some(4)]);
        assert_eq!(m[1].channels(), 1);
    }
}
