//! The host's fixed-rate control loop over the motor-node link, generic over
//! [`Transport`](crate::transport::Transport) (a serial port, a pseudo-terminal to the emulator, or the
//! in-memory link of the tests).
//!
//! # Start-up
//! A `0x00` flushes the line; each node is pinged (its `Pong` must report
//! protocol version 2, else [`StartupError::ProtocolVersion`] names both
//! versions, and the expected channel count), disabled (clearing a fault left
//! from before), configured (watchdog, duty and current limits, encoder
//! counts per revolution from the [`Drive`](crate::drive::Drive)s), its state read (the measured
//! posture must be within [`HostConfig::start_tolerance`] of the start
//! posture), and enabled. Every request is retried up to
//! [`HostConfig::retries`] times. Encoders are incremental: count 0 is
//! position 0 unless [`HostConfig::home_at_rest`] takes the counts read at
//! start-up as the start posture ([`RunReport::homing`] keeps the offsets).
//!
//! # One cycle (pipelined, protocol §7)
//! At each absolute deadline `start + k · period`:
//! 1. **read states**: the `State` replies to the previous cycle's `SetDuty`
//!    (normally already in the OS buffer); the nodes whose reply is missing
//!    after [`HostConfig::reply_grace`] are asked again with `GetState`, all
//!    in one write (up to `retries` rounds within [`HostConfig::retry_budget`]). A reply still
//!    missing is a *lost* reply for that cycle, bridged by the stop rule
//!    below. A node reporting `FAULT` (or no longer `ENABLED`) stops the run.
//! 2. **positions and velocities**: unwrapped encoder counts → joint
//!    positions; velocity by differentiation over the node timestamps,
//!    first-order filter at [`HostConfig::velocity_cutoff_hz`] (the same
//!    estimator as the simulator's `realistic` preset). The state is one
//!    period old when the new command takes effect; with
//!    [`HostConfig::predict`] the controller sees `q + v · m · period`, m ≥ 1
//!    the periods since the state's request was sent (1 but for a bridged state).
//!    Before anything is computed, a measured position outside the joint
//!    limits by more than [`HostConfig::position_margin`] stops the run.
//! 3. **desired sample**: the [`Reference`] at `t = k · period`: a workspace
//!    path through the closed-loop IK ([`Workspace`], `anat run`) or a joint
//!    path as it is ([`JointSpace`], `anat identify --port`).
//! 4. **controller**; a non-finite torque stops the run (nothing is sent).
//! 5. **torque limits**: clamped to the model's effort limits (counted).
//! 6. **torque → duty** through the motor model with the estimated joint
//!    speed (back-EMF compensation), clamped to the duty limit: every duty
//!    sent is within it, so no further check can fail.
//! 7. **send**: one write. By default ([`HostConfig::group`], protocol
//!    version 2) `0x00` then one broadcast `SyncDuty` carrying every node's
//!    duties; the nodes answer with their `State`s in fixed time slots, in
//!    address order, so they never overlap even on one shared return line.
//!    Without it (version 1's exchange), `0x00` then one `SetDuty` per node. On a shared
//!    return line ([`HostConfig::shared_bus`]: several nodes answering on one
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
//! # The stop rule (protocol §7)
//! Safety, not a count of cycles: a transport error (the port closed, a
//! read or write failed) stops the run at once. A reply that comes late
//! (after its cycle's read phase, to any request of the node younger than
//! the bound; seqs are counted per node, so they do not repeat within it) is
//! used in the next cycle; a missing one is bridged on the node's last good
//! state. A state's age is the time since the request it answers was sent;
//! a node whose newest state is older than [`HostConfig::max_state_age`]
//! (40 ms in real time, below the 50 ms watchdog) is asked once more (the
//! host may itself have stalled) and, still without a younger state, stops
//! the run ([`StopReason::LinkLost`]). The bound lies between one control
//! period and the watchdog timeout ([`ConfigError::MaxStateAge`]).
//!
//! # Time-scaled co-simulation
//! A simulated plant slower than real time (`anat_sim --speed S`: the
//! firmware on simulated chips, cycle-exact in simulated time) keeps its
//! clock at `S` × the wall clock. [`HostConfig::sim_speed`] = `S` puts the
//! loop on that clock: every wall-clock quantity (the deadlines, the waits
//! and timeouts, the state-age bound) is stretched by `1 / S`
//! ([`HostConfig::wall_times`]), every measured duration (cycle time,
//! wake-up latency, state age, telemetry) is reported × `S`
//! ([`HostConfig::plant_time`]); the control period, the trajectory time
//! and the node watchdog are the plant's. The host is then, as the plant
//! sees it, `1 / S` times faster than it is: its own timing in real time is
//! shown against `anat mcu-sim` (protocol §7). `S` = 1 is the unscaled loop.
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
//! | 3 | start-up failed ([`StartupError`]: port, a node not answering, wrong node, not at the start posture) |
//! | 4 | interrupted (Ctrl-C / SIGTERM / stop flag) |
//! | 5 | link lost: a node's newest state older than [`HostConfig::max_state_age`], a transport error, or a node that did not acknowledge the final Disable |
//! | 6 | a node reported a fault (watchdog, e-stop, over-current, driver) or refused a set-point |
//! | 7 | a non-finite torque (never sent) or a measured joint outside its limits |
//! | 8 | the IK or the controller failed |

mod bus;
mod config;
mod error;
mod reference;
mod report;
mod rt;
mod run;

pub use config::{node_maps, HostConfig, NodeMap, Pacing, WallTimes};
pub use error::{BusError, ConfigError, GroupError, RequestError, StartupError, TransportFailure};
pub use reference::{Desired, JointSpace, JointTrajectory, Reference, Workspace};
pub use report::{
    status_names, CycleRecord, Histogram, Homing, LoopStats, RunReport, SentCommand,
    ShutdownReport, StopReason, EXIT_CONTROL, EXIT_INTERRUPTED, EXIT_LINK, EXIT_NODE_FAULT,
    EXIT_OK, EXIT_STARTUP, EXIT_UNSAFE,
};
pub use rt::{hold_low_wakeup_latency, lock_memory, set_realtime_priority, WakeupLatencyGuard};
pub use run::HwLoop;

/// Largest number of nodes a [`CycleRecord`] lists.
pub const MAX_NODES: usize = 8;

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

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
