//! The loop: start-up, the cycles, the safe stop (module docs of [`super`]).

use super::bus::{unexpected, Read};
use super::config::{HostConfig, NodeMap, Pacing, WallTimes};
use super::error::{effort_unit, unit, ConfigError, GroupError, RequestError, StartupError};
use super::reference::{Reference, Workspace};
use super::report::{
    CycleRecord, Homing, LoopStats, RunReport, SentCommand, ShutdownReport, StopReason,
};
use super::MAX_NODES;
use crate::drive::Drive;
use crate::frame::{Address, Frame};
use crate::message::{
    ChannelConfig, Config, Message, MsgType, State, Status, CHANNELS, MAX_GROUP, PROTOCOL_VERSION,
};
use crate::transport::{Link, Transport};
use anat_core::control::Controller;
use anat_core::experiment::{MetricsAcc, Record};
use anat_core::kinematics::forward_kinematics;
use anat_core::trajectory::Trajectory;
use anat_core::{Data, Ik, Model};
use nalgebra::SVector;
use std::fmt;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use std::vec::Vec;

/// The loop (module docs).
pub struct HwLoop<'m, T: Transport, const N: usize> {
    pub(super) link: Link<T>,
    pub(super) model: &'m Model<N>,
    pub(super) drives: [Drive; N],
    pub(super) nodes: Vec<NodeMap>,
    pub(super) cfg: HostConfig,
    /// `cfg`'s durations on the wall clock ([`HostConfig::sim_speed`]).
    pub(super) wall: WallTimes,
    pub(super) q_start: SVector<f64, N>,
    pub(super) seq: u8,
    /// Per node: the seq of its last in-cycle request ([`HwLoop::node_seq`]).
    pub(super) node_seqs: Vec<u8>,
    pub(super) stats: LoopStats,
    pub(super) outstanding: Vec<Option<u8>>,
    /// Per node: the newest state received and not yet used, with its request.
    pub(super) fresh: Vec<Option<(State, Sent)>>,
    /// Per node: the request whose reply is the state in use.
    pub(super) good: Vec<Option<Sent>>,
    /// Per node: its recent requests (a late reply is matched against them).
    pub(super) recent: Vec<Recent>,
    pub(super) last_ts: Vec<Option<u32>>,
    pub(super) last_reply: Vec<Option<u64>>,
    pub(super) raw: [i32; N],
    pub(super) counts: [i64; N],
    pub(super) q: SVector<f64, N>,
    pub(super) v: SVector<f64, N>,
    pub(super) data: Data<N>,
    pub(super) homing: Option<Homing<N>>,
    /// Shared line: the last request whose reply has not come yet (node
    /// index, seq, when its reply is surely over).
    pub(super) pending: Option<(usize, u8, Instant)>,
}

/// A request sent to a node: its seq, when it went out, in which cycle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct Sent {
    pub(super) seq: u8,
    pub(super) at: Instant,
    pub(super) cycle: u64,
}

/// How many of a node's requests a reply may answer (those younger than
/// [`HostConfig::max_state_age`]; the node's seq counts to 256 before it repeats).
const RECENT: usize = 128;

/// A node's last [`RECENT`] requests.
#[derive(Debug, Clone, Copy)]
pub(super) struct Recent {
    slots: [Option<Sent>; RECENT],
    next: usize,
}

impl Default for Recent {
    fn default() -> Self {
        Recent {
            slots: [None; RECENT],
            next: 0,
        }
    }
}

impl Recent {
    pub(super) fn note(&mut self, s: Sent) {
        if let Some(slot) = self.slots.get_mut(self.next) {
            *slot = Some(s);
        }
        self.next = (self.next + 1) % RECENT;
    }

    /// The newest request with `seq` sent after `oldest` (older replies are
    /// past the state-age bound, and their seq may repeat).
    pub(super) fn find(&self, seq: u8, oldest: Option<Instant>) -> Option<Sent> {
        self.slots
            .iter()
            .flatten()
            .filter(|s| s.seq == seq && oldest.is_none_or(|o| s.at >= o))
            .max_by_key(|s| s.at)
            .copied()
    }
}

impl<T: Transport, const N: usize> fmt::Debug for HwLoop<'_, T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("HwLoop")
            .field("nodes", &self.nodes)
            .field("cfg", &self.cfg)
            .finish_non_exhaustive()
    }
}

fn secs(d: Duration) -> f64 {
    d.as_secs_f64()
}

/// The deadline of cycle `k` on the wall clock: `k` control periods of the
/// plant's clock after `start`, stretched by `1 / sim_speed` (no drift from
/// a rounded wall period).
fn at(cfg: &HostConfig, start: Instant, k: u64) -> Instant {
    let ns = u64::try_from(cfg.control_dt.as_nanos()).unwrap_or(u64::MAX);
    start + cfg.wall_time(Duration::from_nanos(ns.saturating_mul(k)))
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
    ) -> Result<Self, ConfigError> {
        let mut hits = [0usize; N];
        for m in &nodes {
            for (ch, j) in m.joints.iter().enumerate() {
                let Some(j) = *j else { continue };
                match hits.get_mut(j) {
                    Some(h) => *h += 1,
                    None => {
                        return Err(ConfigError::NoSuchJoint {
                            node: m.address.get(),
                            channel: ch + 1,
                            joint: j + 1,
                            joints: N,
                        })
                    }
                }
            }
        }
        if let Some((j, &h)) = hits.iter().enumerate().find(|(_, &h)| h != 1) {
            return Err(ConfigError::JointChannels {
                joint: j + 1,
                channels: h,
            });
        }
        if nodes.len() > MAX_NODES {
            return Err(ConfigError::TooManyNodes {
                nodes: nodes.len(),
                max: MAX_NODES,
            });
        }
        cfg.check()?;
        if cfg.group {
            for (i, m) in nodes.iter().enumerate() {
                if usize::from(m.address.get()) != i + 1 || i >= MAX_GROUP {
                    return Err(GroupError {
                        position: i + 1,
                        address: m.address.get(),
                        max: MAX_GROUP,
                    }
                    .into());
                }
            }
        }
        let n = nodes.len();
        Ok(HwLoop {
            link: Link::new(transport),
            data: Data::new(model),
            model,
            drives,
            nodes,
            wall: cfg.wall_times(),
            cfg,
            q_start,
            seq: 0,
            node_seqs: vec![0; n],
            stats: LoopStats::default(),
            outstanding: vec![None; n],
            fresh: vec![None; n],
            good: vec![None; n],
            recent: vec![Recent::default(); n],
            last_ts: vec![None; n],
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
    fn startup(&mut self) -> Result<(), StartupError> {
        self.write(&[0])?;
        // Drop whatever was waiting on the line.
        while !matches!(self.read(Duration::ZERO)?, Read::Timeout) {}
        for k in 0..self.nodes.len() {
            let node = self.nodes[k].address;
            match self.request(node, Message::Ping)? {
                Some(Message::Pong(p)) => {
                    if p.protocol_version != PROTOCOL_VERSION {
                        return Err(StartupError::ProtocolVersion {
                            node: node.get(),
                            version: p.protocol_version,
                            expected: PROTOCOL_VERSION,
                        });
                    }
                    if p.channels != self.nodes[k].channels() {
                        return Err(StartupError::Channels {
                            node: node.get(),
                            channels: p.channels,
                            expected: self.nodes[k].channels(),
                        });
                    }
                }
                Some(m) => return Err(unexpected(node, MsgType::Ping, &m).into()),
                None => return Err(self.no_answer(node, MsgType::Ping).into()),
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
                Some(m) => return Err(unexpected(node, MsgType::GetState, &m).into()),
                None => return Err(self.no_answer(node, MsgType::GetState).into()),
            }
        }
        if self.cfg.home_at_rest {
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
                return Err(StartupError::AwayFromStart {
                    joint: j + 1,
                    position: self.q[j],
                    distance: d,
                    start: self.q_start[j],
                    tolerance: self.cfg.start_tolerance,
                    unit: unit(self.model.joints()[j].is_revolute()),
                });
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

    /// Runs a workspace path through the closed-loop IK: start-up, enable,
    /// the cycles, the safe stop. `telemetry` sees every cycle after its send
    /// (keep it short: it runs inside the cycle).
    pub fn run<Tr: Trajectory + ?Sized>(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        ik: &mut Ik<N>,
        traj: &Tr,
        stop: &AtomicBool,
        telemetry: &mut dyn FnMut(&CycleRecord<N>),
    ) -> RunReport<N> {
        self.run_reference(ctrl, &mut Workspace { ik, traj }, stop, telemetry)
    }

    /// [`HwLoop::run`] for any [`Reference`] (a joint-space path:
    /// [`super::JointSpace`]). Its first sample should be the start posture:
    /// start-up checks the arm against the start posture, not the reference.
    pub fn run_reference(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        reference: &mut dyn Reference<N>,
        stop: &AtomicBool,
        telemetry: &mut dyn FnMut(&CycleRecord<N>),
    ) -> RunReport<N> {
        let mut acc = MetricsAcc::default();
        let reason = match self.startup() {
            Err(e) => StopReason::Startup(e),
            Ok(()) => match self.enable_all() {
                Err(e) => StopReason::Startup(e.into()),
                Ok(()) => self.cycles(ctrl, reference, stop, telemetry, &mut acc),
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

    fn enable_all(&mut self) -> Result<(), RequestError> {
        for k in 0..self.nodes.len() {
            self.expect_ack(k, Message::Enable)?;
        }
        Ok(())
    }

    fn cycles(
        &mut self,
        ctrl: &mut dyn Controller<N>,
        reference: &mut dyn Reference<N>,
        stop: &AtomicBool,
        telemetry: &mut dyn FnMut(&CycleRecord<N>),
        acc: &mut MetricsAcc<N>,
    ) -> StopReason {
        let dt = secs(self.cfg.control_dt);
        // Deadlines, waits and bounds on the wall clock; what is measured on
        // it is reported on the plant's (`HostConfig::sim_speed`).
        let period = self.wall.control_dt;
        let n_cycles = (self.cfg.duration / dt).round() as u64 + 1;
        // A state read now, after Enable, is cycle 0's (the start-up read
        // may be long past on a slow start).
        for i in 0..self.nodes.len() {
            let node = self.nodes[i].address;
            let at = self.link.now();
            match self.request(node, Message::GetState) {
                Ok(Some(Message::State(s))) => {
                    let sent = Sent {
                        seq: 0,
                        at,
                        cycle: 0,
                    };
                    self.fresh[i] = Some((s, sent));
                }
                Ok(Some(m)) => {
                    return StopReason::Startup(unexpected(node, MsgType::GetState, &m).into())
                }
                Ok(None) => {
                    return StopReason::Startup(self.no_answer(node, MsgType::GetState).into())
                }
                Err(error) => {
                    return StopReason::Transport {
                        error,
                        cycle: 0,
                        last_reply_cycle: None,
                    }
                }
            }
        }
        let start = self.link.now();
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
                    let mut deadline = at(&self.cfg, start, k);
                    self.link.sleep_until(deadline);
                    let wake = self.link.now();
                    let late = wake.saturating_duration_since(deadline);
                    if late >= period {
                        // Missed: skip to the current period, never catch up in a burst.
                        let skip = (late.as_nanos() / period.as_nanos()) as u64;
                        self.stats.deadline_misses += skip;
                        for s in 0..skip.min(1000) {
                            // Keep the reference continuous (a stateful reference: the IK).
                            let t = (k + s) as f64 * dt;
                            if let Err(error) = reference.step(self.model, t, dt) {
                                return StopReason::Control { error, cycle: k };
                            }
                        }
                        k += skip;
                        if k >= n_cycles {
                            return StopReason::Completed;
                        }
                        deadline = at(&self.cfg, start, k);
                    }
                    (wake, deadline)
                }
                Pacing::FreeRun => {
                    let now = self.link.now();
                    (now, now)
                }
            };
            let late = self
                .cfg
                .plant_time(wake.saturating_duration_since(deadline));
            self.stats.wake_latency.push(late);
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
            // The stop rule (module docs): a missing reply is bridged on the
            // node's last good state while that is younger than the bound;
            // an older one is asked for once more first.
            match self.repoll_stale(k) {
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
            let now = self.link.now();
            let mut oldest = Duration::ZERO;
            for i in 0..self.nodes.len() {
                let node = self.nodes[i].address.get();
                // A reply still to come is taken when it comes (`recent`).
                self.outstanding[i] = None;
                match self.fresh[i].take() {
                    Some((s, sent)) => {
                        if sent.cycle + 1 < k {
                            self.stats.late += 1;
                        }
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
                        self.good[i] = Some(sent);
                    }
                    None => {
                        all = false;
                        lost_now += 1;
                        self.stats.lost += 1;
                    }
                }
                let age =
                    self.good[i].map_or(Duration::MAX, |g| now.saturating_duration_since(g.at));
                if age > self.wall.max_state_age {
                    return StopReason::LinkLost {
                        node,
                        age_ms: self.cfg.plant_time(age).as_secs_f64() * 1e3,
                        max_state_age_ms: self.cfg.max_state_age.as_secs_f64() * 1e3,
                        cycle: k,
                        last_reply_cycle: self.last_reply[i],
                    };
                }
                oldest = oldest.max(age);
            }
            self.stats.state_age.push(self.cfg.plant_time(oldest));
            if all {
                last_all = Some(k);
            }
            for j in 0..N {
                let l = &self.model.limits()[j];
                let q = self.q[j];
                let m = self.cfg.position_margin;
                if !(q >= l.lower - m && q <= l.upper + m) {
                    return StopReason::JointLimit {
                        joint: j + 1,
                        position: q,
                        lower: l.lower,
                        upper: l.upper,
                        margin: m,
                        unit: unit(self.model.joints()[j].is_revolute()),
                        cycle: k,
                    };
                }
            }
            // 3. Desired sample.
            let t = k as f64 * dt;
            let (js, x_d, ik_error) = match reference.step(self.model, t, dt) {
                Ok(d) => (d.joint, d.x, d.ik_error),
                Err(error) => return StopReason::Control { error, cycle: k },
            };
            // 4. Controller. A state is at least one period old when the
            // command takes effect; a bridged one older by whole periods.
            let mut q_ctrl = self.q;
            if self.cfg.predict {
                for (i, m) in self.nodes.iter().enumerate() {
                    let periods = self.good[i].map_or(1, |g| k.saturating_sub(g.cycle).max(1));
                    for &j in m.joints.iter().flatten() {
                        q_ctrl[j] += self.v[j] * dt * periods as f64;
                    }
                }
            }
            let out = match ctrl.update(&q_ctrl, &self.v, &js.q, &js.v, &js.a) {
                Ok(o) => o,
                Err(error) => return StopReason::Control { error, cycle: k },
            };
            // 5.–7. A non-finite torque is never sent; torque limits, torque → duty
            // (clamped to the duty limit, so every duty sent is within it).
            let mut tau = out.tau;
            let mut duty = [0i16; N];
            for j in 0..N {
                if !tau[j].is_finite() {
                    return StopReason::NonFiniteTorque {
                        joint: j + 1,
                        value: tau[j],
                        unit: effort_unit(self.model.joints()[j].is_revolute()),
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
                // Back-EMF compensated at the desired velocity: on the measured
                // one the filter's lag and the encoder quantisation reach the
                // joint as torque K·(q̇_meas − q̇) (1.18 mm on the rectangle over
                // the emulator, against 0.114 mm); at q̇_d the remainder
                // K·(q̇_d − q̇) damps the velocity error.
                duty[j] = d.motor.duty_for_torque(tau[j], js.v[j]).clamp(-lim, lim);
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
                // The group's seq is taken below, once for every node.
                let seq = if self.cfg.group { 0 } else { self.node_seq(i) };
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
            if self.cfg.group {
                // One SyncDuty; the replies come in their slots (protocol §7).
                let mut d = [[0i16; CHANNELS]; MAX_NODES];
                for (i, f) in frames.iter().enumerate().take(n) {
                    if let Message::SetDuty { duty } = f.message {
                        d[i] = duty;
                    }
                }
                let seq = self.group_seq();
                let at = self.link.now();
                for (i, c) in sent.iter_mut().enumerate().take(n) {
                    c.seq = seq;
                    self.outstanding[i] = Some(seq);
                    self.recent[i].note(Sent { seq, at, cycle: k });
                }
                let Some(msg) = Message::sync_duty(d.get(..n).unwrap_or(&[])) else {
                    // `new` checked 1..=MAX_GROUP nodes; nothing to send otherwise.
                    return StopReason::Completed;
                };
                let frame = Frame::new(Address::BROADCAST, seq, msg);
                if let Err(error) = self.send_frames(core::slice::from_ref(&frame)) {
                    return StopReason::Transport {
                        error,
                        cycle: k,
                        last_reply_cycle: last_all,
                    };
                }
            } else if self.cfg.shared_bus {
                // One request in flight at a time; the last reply is read at
                // the next deadline.
                for (i, f) in frames.iter().enumerate().take(n) {
                    let until = self.link.now() + self.wall.exchange_timeout;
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
            } else {
                let at = self.link.now();
                for (i, f) in frames.iter().enumerate().take(n) {
                    self.recent[i].note(Sent {
                        seq: f.seq,
                        at,
                        cycle: k,
                    });
                }
                if let Err(error) = self.send_frames(frames.get(..n).unwrap_or(&[])) {
                    return StopReason::Transport {
                        error,
                        cycle: k,
                        last_reply_cycle: last_all,
                    };
                }
            }
            let busy = self
                .cfg
                .plant_time(self.link.now().saturating_duration_since(wake));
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
                x_d,
                tau,
                sliding: out.sliding,
            };
            acc.push(&rec, ik_error);
            telemetry(&CycleRecord {
                cycle: k,
                t,
                wall: secs(self.cfg.plant_time(wake.saturating_duration_since(start))),
                q: self.q,
                v: self.v,
                q_d: js.q,
                v_d: js.v,
                x,
                x_d,
                tau,
                duty,
                sent,
                sent_len: n,
                lost: lost_now,
                busy_us: busy.as_micros().min(u128::from(u32::MAX)) as u32,
                late_us: late.as_micros().min(u128::from(u32::MAX)) as u32,
            });
            k += 1;
        }
    }

    /// The safe stop: PWM off on every node (module docs).
    fn shutdown(&mut self) -> ShutdownReport {
        let mut rep = ShutdownReport::default();
        // A reply still on a shared line would collide with the Disables' Acks.
        if let Err(e) = self.settle(None, 0) {
            rep.error = Some(e.into());
        }
        self.outstanding.iter_mut().for_each(|o| *o = None);
        for _ in 0..2 {
            let seq = self.next_seq();
            if let Err(e) =
                self.send_frames(&[Frame::new(Address::BROADCAST, seq, Message::Disable)])
            {
                rep.error = Some(e.into());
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
                    // Silence is what `not_acknowledged` says; anything else is kept.
                    if rep.error.is_none() && !matches!(e, RequestError::NoAnswer { .. }) {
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
