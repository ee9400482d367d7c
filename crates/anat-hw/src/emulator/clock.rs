//! The emulator's time: the [`Clock`] (real time or lock-step), stepping
//! the plant with the nodes' duties, sampling encoders and currents, the
//! watchdogs, and the serve loop ([`Emulator::run`]).

use super::node::{Event, EventKind, Node, Sample};
use super::{Emulator, EmulatorError};
use crate::message::ChannelState;
use crate::transport::Transport;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Largest number of periods a real-time emulator integrates in one go to
/// catch up with the wall clock before it skips ahead.
pub const MAX_CATCH_UP: u32 = 20;

/// How late past its intended wake-up (µs) the serve loop counts itself as
/// stalled (preempted), and serves the bytes in hand before its watchdogs.
const STALL_US: u64 = 1_000;

/// How the emulator's plant time advances (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Clock {
    /// With the wall clock.
    RealTime,
    /// One period per complete round of set-points.
    LockStep,
}

impl<const N: usize> Emulator<N> {
    /// Node clock: plant time (plus time skipped in overruns), µs.
    pub(super) fn node_time_us(&self) -> u64 {
        (self.steps + self.skipped) * self.period_us
    }

    /// Sets every joint's bridge in the plant from its node's duty and mode.
    pub(super) fn sync_bridges(&mut self) {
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
    pub(super) fn current_a(&self, j: usize) -> f64 {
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

    pub(super) fn sample(&self, node: usize) -> Sample {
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
    pub(super) fn advance(&mut self, now_us: u64) {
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
                        channel: c + 1,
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

    pub(super) fn next_watchdog_us(&self) -> Option<u64> {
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
            // Watchdogs first: a command arriving after the timeout is too
            // late. But an emulator that woke late (preempted: a real node
            // never is) may hold bytes that arrived in time, during its stall.
            let stalled = now > wake + STALL_US;
            if !stalled {
                self.check_watchdogs(now);
            }
            if n > 0 {
                self.receive(buf.get(..n).unwrap_or(&[]), now);
            }
            if stalled {
                self.check_watchdogs(now);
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
