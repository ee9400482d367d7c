//! Settings of the loop: the node map, pacing, [`HostConfig`].

use crate::frame::Address;
use crate::message::CHANNELS;
use std::time::Duration;
use std::vec::Vec;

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
    /// Control period `control_dt` (1 ms), the name `anat` and `anat run --control-dt` use.
    pub control_dt: Duration,
    /// Deadlines or free run.
    pub pacing: Pacing,
    /// Trajectory time to run, s (the run has `round(duration / control_dt) + 1` cycles).
    pub duration: f64,
    /// Node watchdog timeout configured at start-up, ms.
    pub watchdog_ms: u16,
    /// Oldest node state the controller may act on (module docs, "The stop
    /// rule"): a node whose newest state is older stops the run. Must lie
    /// between one control period and the watchdog timeout.
    pub max_state_age: Duration,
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
    pub home_at_rest: bool,
    /// The nodes share one return line (a bus): one request in flight at a
    /// time, each reply awaited before the next node's request (module docs).
    /// `false`: every node's request in one write (one link per node, or an
    /// emulator).
    pub shared_bus: bool,
    /// With [`HostConfig::shared_bus`]: how long a reply is awaited before
    /// the next node's request goes out anyway.
    pub exchange_timeout: Duration,
    /// The group exchange of protocol version 2 (default): each cycle's
    /// duties go out in one broadcast `SyncDuty`, and the nodes (addresses
    /// `1..=n`) answer in fixed time slots in address order, which keeps a
    /// shared return line free of collisions at 1 kHz (protocol §7). `false`:
    /// one `SetDuty` per node (one write, or polled with
    /// [`HostConfig::shared_bus`]). With `shared_bus` too, a missing reply
    /// is not asked for again within the cycle (a GetState could overlap a
    /// slot still running): it comes late or is bridged by the stop rule.
    pub group: bool,
}

impl HostConfig {
    /// Real-time defaults: 1 kHz, watchdog 50 ms, state age at most 40 ms
    /// (module docs, "The stop rule"), 3 retry rounds,
    /// 200 µs reply grace, 300 µs per round within 700 µs, 100 Hz velocity
    /// filter; no homing; the group exchange; retries in one write (a 2 ms
    /// exchange timeout should [`HostConfig::shared_bus`] be set).
    pub fn realtime(duration: f64) -> HostConfig {
        HostConfig {
            control_dt: Duration::from_millis(1),
            pacing: Pacing::RealTime,
            duration,
            watchdog_ms: 50,
            max_state_age: Duration::from_millis(40),
            retries: 3,
            reply_grace: Duration::from_micros(200),
            retry_timeout: Duration::from_micros(300),
            retry_budget: Duration::from_micros(700),
            request_timeout: Duration::from_millis(50),
            velocity_cutoff_hz: 100.0,
            position_margin: 0.05,
            start_tolerance: 0.05,
            predict: true,
            home_at_rest: false,
            shared_bus: false,
            exchange_timeout: Duration::from_millis(2),
            group: true,
        }
    }

    /// Free-run defaults for a lock-step emulator: as [`HostConfig::realtime`]
    /// but no deadlines, replies (and shared-line exchanges) awaited up to
    /// 100 ms, watchdog 1 s and state age at most 500 ms (a free run on a
    /// loaded machine may pause).
    pub fn free_run(duration: f64) -> HostConfig {
        HostConfig {
            pacing: Pacing::FreeRun,
            watchdog_ms: 1000,
            max_state_age: Duration::from_millis(500),
            reply_grace: Duration::from_millis(100),
            retry_timeout: Duration::from_millis(100),
            retry_budget: Duration::from_millis(400),
            request_timeout: Duration::from_millis(200),
            exchange_timeout: Duration::from_millis(100),
            ..HostConfig::realtime(duration)
        }
    }
}
