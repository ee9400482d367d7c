//! The emulator's time: the [`Clock`] (real time or lock-step), stepping
//! the plant with the nodes' duties, sampling encoders and currents, the
//! watchdogs, and the serve loop ([`Emulator::run`]).

use super::node::{Event, EventKind, Node, Sample};
use super::{Emulator, EmulatorError};
use crate::message::ChannelState;
use crate::plant::Plant;
use crate::transport::Transport;
use anat_core::Error as PlantError;
use nalgebra::SVector;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Condvar, Mutex, MutexGuard};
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
            .forward(duty, self.v_now[j])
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
                    encoder: d.counts(self.q_now[j]) as i32,
                    current_ma: ma.clamp(-32768.0, 32767.0) as i16,
                };
            }
        }
        s
    }

    /// Integrates one plant period with the torques the motors give now.
    pub(super) fn advance(&mut self, now_us: u64) {
        if !self.pre_step(now_us) {
            return;
        }
        match self.plant.step() {
            Ok(()) => {
                self.steps += 1;
                self.q_now = *self.plant.q();
                self.v_now = *self.plant.v();
                if self.cfg.record {
                    self.log.plant_q.push(*self.plant.q());
                }
            }
            Err(e) => self.plant_failed(e, now_us),
        }
    }

    fn plant_failed(&mut self, e: PlantError, now_us: u64) {
        self.failed = Some(e);
        self.events.push(Event {
            t_us: now_us,
            node: 0,
            kind: EventKind::PlantError,
        });
    }

    /// Posts one period to the plant's thread with the bridges as they are now.
    fn post_step(&mut self, now_us: u64, stepper: &Stepper<N>) {
        if !self.pre_step(now_us) {
            return;
        }
        let bridges = core::array::from_fn(|j| self.plant.bridge(j));
        let mut g = stepper.lock();
        g.bridges = bridges;
        if g.pending >= u64::from(MAX_CATCH_UP) {
            // The plant thread is too far behind: skip, the plant loses that time.
            self.overruns += 1;
            self.skipped += g.pending;
            g.pending = 0;
        }
        g.pending += 1;
        self.plant_lag = self.plant_lag.max(g.pending);
        stepper.wake.notify_one();
    }

    /// Takes the plant thread's newest period.
    fn pull(&mut self, stepper: &Stepper<N>, now_us: u64) {
        let mut g = stepper.lock();
        self.steps = g.steps;
        self.q_now = g.q;
        self.v_now = g.v;
        if self.cfg.record {
            self.log.plant_q.append(&mut g.log);
        }
        if let Some(e) = g.failed.take() {
            drop(g);
            self.plant_failed(e, now_us);
        }
    }

    /// Over-current and the bridges before a period; `false` once the plant failed.
    fn pre_step(&mut self, now_us: u64) -> bool {
        if self.failed.is_some() {
            return false;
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
        true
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
    /// In real time the plant is integrated on a second thread (module docs).
    pub fn run<T: Transport>(
        &mut self,
        port: &mut T,
        stop: &AtomicBool,
        mut on_event: impl FnMut(&Event),
    ) -> Result<(), EmulatorError<T::Error>> {
        if self.cfg.clock != Clock::RealTime || self.failed.is_some() {
            return self.serve(port, stop, &mut on_event, None);
        }
        let stepper = Stepper {
            state: Mutex::new(Stepped {
                bridges: core::array::from_fn(|j| self.plant.bridge(j)),
                pending: 0,
                quit: false,
                steps: self.steps,
                q: self.q_now,
                v: self.v_now,
                failed: None,
                log: Vec::new(),
            }),
            wake: Condvar::new(),
        };
        let mut plant = self.plant.clone();
        let record = self.cfg.record;
        std::thread::scope(|s| {
            let st = &stepper;
            let worker = s.spawn(move || {
                integrate(&mut plant, st, record);
                plant
            });
            let r = self.serve(port, stop, &mut on_event, Some(st));
            st.lock().quit = true;
            st.wake.notify_one();
            if let Ok(plant) = worker.join() {
                self.plant = plant;
            }
            // Periods integrated after the last pull.
            let mut g = st.lock();
            if record {
                self.log.plant_q.append(&mut g.log);
            }
            self.steps = g.steps;
            self.q_now = g.q;
            self.v_now = g.v;
            r
        })
    }

    fn serve<T: Transport>(
        &mut self,
        port: &mut T,
        stop: &AtomicBool,
        on_event: &mut impl FnMut(&Event),
        stepper: Option<&Stepper<N>>,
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
            if let Some(st) = stepper {
                self.pull(st, now);
            }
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
                    match stepper {
                        Some(st) => self.post_step(next_tick_us, st),
                        None => self.advance(next_tick_us),
                    }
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

/// What the serve loop and the plant's thread share ([`Emulator::run`]).
struct Stepper<const N: usize> {
    state: Mutex<Stepped<N>>,
    wake: Condvar,
}

impl<const N: usize> Stepper<N> {
    fn lock(&self) -> MutexGuard<'_, Stepped<N>> {
        // Neither side panics while holding it; a poisoned lock still holds valid data.
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }
}

struct Stepped<const N: usize> {
    /// Per joint: the bridge (duty fraction, on) for the periods to integrate.
    bridges: [(f64, bool); N],
    /// Periods posted and not yet integrated.
    pending: u64,
    quit: bool,
    /// After the last integrated period: periods so far, q, v.
    steps: u64,
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    failed: Option<PlantError>,
    /// With [`super::EmulatorConfig::record`]: q after each period not yet pulled.
    log: Vec<SVector<f64, N>>,
}

/// The plant's thread: integrates each posted period, publishes the state.
fn integrate<const N: usize>(plant: &mut Plant<N>, st: &Stepper<N>, record: bool) {
    loop {
        let bridges = {
            let mut g = st.lock();
            while g.pending == 0 && !g.quit {
                g = st.wake.wait(g).unwrap_or_else(|p| p.into_inner());
            }
            if g.quit {
                return;
            }
            g.pending -= 1;
            g.bridges
        };
        for (j, &(fraction, on)) in bridges.iter().enumerate() {
            plant.set_bridge(j, fraction, on);
        }
        let r = plant.step();
        let mut g = st.lock();
        match r {
            Ok(()) => {
                g.steps += 1;
                g.q = *plant.q();
                g.v = *plant.v();
                if record {
                    g.log.push(*plant.q());
                }
            }
            Err(e) => {
                g.failed = Some(e);
                return;
            }
        }
    }
}
