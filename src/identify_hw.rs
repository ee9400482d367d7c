//! `anat identify --port`: the excitation through the hardware loop (the
//! pty of `anat mcu-sim`, the firmware under simulation, or a real rig).
//!
//! One continuous run, so that the arm is never left unpowered mid-air: a
//! quintic move from the rest posture (where the loop's start-up check wants
//! the arm) to the excitation's start, the excitation's periods, a move to
//! the held-out excitation's start, its periods, and a move back to rest
//! (so that the next `anat run` starts). The tracking law is computed torque
//! on the nominal model, as on the simulated plant: it follows the excitation
//! closely enough that the motion run is the one optimised, and the estimate
//! does not depend on the law (identification uses the measured positions
//! and the torques sent, not the reference).

use crate::error::{AppError, AppResult};
use crate::hw_cli::{csv_header, csv_row, drive, Drive, LinkArgs};
use anat_core::trajectory::quintic;
use anat_core::{ComputedTorque, JointSample, Model};
use anat_hw::drive::anat_drives;
use anat_hw::hwloop::{CycleRecord, JointSpace, JointTrajectory};
use anat_ident::{Fourier, Log};
use indicatif::ProgressBar;
use nalgebra::{DMatrix, SVector};
use std::sync::Mutex;

/// Joints the hardware loop drives (the ANAT's drives).
const DOF: usize = 5;

/// One piece of the run.
#[derive(Clone, Debug)]
enum Piece {
    /// Rest-to-rest quintic move.
    Move {
        from: SVector<f64, DOF>,
        to: SVector<f64, DOF>,
    },
    /// Whole periods of an excitation.
    Excite(Fourier),
}

/// The joint path of the run: pieces back to back, each starting on a
/// whole control period.
#[derive(Clone, Debug)]
pub struct ExcitationRun {
    pieces: Vec<(f64, f64, Piece)>,
    /// Start cycle and cycle count of the identification excitation.
    pub excite: (usize, usize),
    /// Start cycle and cycle count of the held-out excitation.
    pub held: (usize, usize),
    /// The control period the windows count in \[s\].
    pub dt: f64,
}

/// A quintic move's duration: at most half of the velocity and acceleration
/// limits (peaks 1.875 Δ/T and 5.77 Δ/T²), at least 1 s, on whole 0.1 s.
fn move_time(
    model: &Model<DOF>,
    accel: &[f64],
    from: &SVector<f64, DOF>,
    to: &SVector<f64, DOF>,
) -> f64 {
    let mut t: f64 = 1.0;
    for j in 0..DOF {
        let d = (to[j] - from[j]).abs();
        let v = model.limits()[j].velocity;
        if v.is_finite() && v > 0.0 {
            t = t.max(1.875 * d / (0.5 * v));
        }
        t = t.max((5.7735 * d / (0.5 * accel[j])).sqrt());
    }
    (t * 10.0).ceil() / 10.0
}

impl ExcitationRun {
    /// From `rest` to the excitation (its periods), to the held-out one
    /// (its periods), back to `rest`; `dt` is the control period.
    pub fn new(
        model: &Model<DOF>,
        accel: &[f64],
        rest: SVector<f64, DOF>,
        [(exc, periods), (held, held_periods)]: [(&Fourier, usize); 2],
        dt: f64,
    ) -> Self {
        let start = |f: &Fourier| f.sample::<DOF>(0.0)[0];
        let cycles = |d: f64| (d / dt).round() as usize;
        let mut pieces = Vec::new();
        let mut t = 0.0;
        let mut windows = Vec::new();
        let push_move = |pieces: &mut Vec<_>, t: &mut f64, from, to| {
            let d = move_time(model, accel, &from, &to);
            pieces.push((*t, d, Piece::Move { from, to }));
            *t += d;
        };
        push_move(&mut pieces, &mut t, rest, start(exc));
        for (f, n) in [(exc, periods), (held, held_periods)] {
            if !windows.is_empty() {
                push_move(&mut pieces, &mut t, start(exc), start(f));
            }
            let d = f.period * n as f64;
            windows.push((cycles(t), cycles(d)));
            pieces.push((t, d, Piece::Excite(f.clone())));
            t += d;
        }
        push_move(&mut pieces, &mut t, start(held), rest);
        ExcitationRun {
            pieces,
            excite: windows[0],
            held: windows[1],
            dt,
        }
    }
}

impl JointTrajectory<DOF> for ExcitationRun {
    fn duration(&self) -> f64 {
        self.pieces.last().map_or(0.0, |(t, d, _)| t + d)
    }

    fn sample(&self, t: f64) -> JointSample<DOF> {
        let i = self
            .pieces
            .iter()
            .rposition(|(t0, _, _)| t >= *t0)
            .unwrap_or(0);
        let (t0, d, piece) = &self.pieces[i];
        let s = (t - t0).clamp(0.0, *d);
        match piece {
            Piece::Move { from, to } => {
                let (p, dp, ddp) = quintic(s / d);
                let delta = to - from;
                JointSample {
                    q: from + delta * p,
                    v: delta * (dp / d),
                    a: delta * (ddp / (d * d)),
                }
            }
            Piece::Excite(f) => {
                let [q, v, a] = f.sample::<DOF>(s);
                JointSample { q, v, a }
            }
        }
    }
}

/// What the run gives: the identification log, the held-out log, the
/// telemetry CSV (the layout of `anat run --telemetry`) and a summary line.
pub struct HwLogs {
    /// The identification excitation's log.
    pub log: Log,
    /// The held-out excitation's log.
    pub held: Log,
    /// Every cycle, as `anat run` writes it.
    pub telemetry: String,
    /// Tracking and link statistics, for the printout.
    pub summary: String,
}

/// Runs `path` through the loop with computed torque on `nominal`
/// (critically damped at `wn`) and cuts the two logs out of the cycles.
///
/// A row pairs the torque sent in cycle k with the position the nodes
/// measured when that torque arrived (the state read in cycle k + 1): the
/// pairing of the simulated excitation, where the position is measured when
/// the torque starts to act. Cycles a missed deadline skipped are filled
/// (positions interpolated, the torque the node held).
pub fn run_excitation(
    port: &str,
    link: &LinkArgs,
    nominal: &Model<DOF>,
    rest: SVector<f64, DOF>,
    path: &ExcitationRun,
    wn: f64,
    pb: &ProgressBar,
) -> AppResult<HwLogs> {
    let dt = path.dt;
    let mut ctrl = ComputedTorque::critically_damped(nominal, wn)
        .map_err(|e| AppError::input(format!("computed torque: {e}")))?;
    let duration = path.duration();
    let d = Drive {
        port,
        link,
        model: nominal,
        q_start: rest,
        control_dt: dt,
        duration,
        what: format!(
            "{duration:.3} s of excitation (moves from and back to the rest posture included)"
        ),
    };
    let records: Mutex<Vec<CycleRecord<DOF>>> = Mutex::new(Vec::new());
    eprint!("anat identify: ");
    let driven = drive(
        &d,
        &mut ctrl,
        &mut JointSpace::new(nominal, path),
        |r: CycleRecord<DOF>| {
            if r.cycle.is_multiple_of(100) {
                pb.set_position(r.cycle);
            }
            if let Ok(mut v) = records.lock() {
                v.push(r);
            }
        },
    )
    .map_err(|code| AppError::Hardware {
        code,
        message: "the hardware loop did not start (see above)".into(),
    })?;
    let code = driven.report.exit_code();
    if code != 0 {
        return Err(AppError::Hardware {
            code,
            message: format!("the excitation stopped: {}", driven.report.reason),
        });
    }
    if driven.dropped > 0 {
        return Err(AppError::runtime(format!(
            "{} cycles of the log were dropped (the log could not be kept up with)",
            driven.dropped
        )));
    }
    let records = records
        .into_inner()
        .map_err(|_| AppError::runtime("the log was poisoned by a panic"))?;
    let mut telemetry = Vec::new();
    let _ = csv_header(&mut telemetry);
    for r in &records {
        let _ = csv_row(&mut telemetry, r);
    }
    // The torque the drives applied: the duty sent at the measured velocity
    // over the period it was applied, read at the next cycle's state. The
    // loop compensates back-EMF at the desired velocity, so the torque it
    // computed differs from the applied one by K·(q̇_d − q̇); at the measured
    // velocity only the estimate's own error K·(q̇_est − q̇) is left.
    let drives = anat_drives();
    let next_v: std::collections::HashMap<u64, SVector<f64, DOF>> =
        records.windows(2).map(|w| (w[0].cycle, w[1].v)).collect();
    let applied = |r: &CycleRecord<DOF>| -> SVector<f64, DOF> {
        let v = next_v.get(&r.cycle).unwrap_or(&r.v);
        SVector::from_fn(|j, _| drives[j].motor.forward(r.duty[j], v[j]).torque_nm)
    };
    let (q, tau, filled) = per_cycle(&records, applied);
    let cut = |(k0, n): (usize, usize)| -> AppResult<Log> {
        if k0 + n + 1 > q.len() {
            return Err(AppError::runtime(format!(
                "the run has {} cycles, the excitation needs {}",
                q.len(),
                k0 + n + 1
            )));
        }
        Ok(Log {
            dt,
            q: DMatrix::from_fn(n, DOF, |r, j| q[k0 + r + 1][j]),
            tau: DMatrix::from_fn(n, DOF, |r, j| tau[k0 + r][j]),
        })
    };
    let st = &driven.report.stats;
    let m = &driven.report.metrics;
    let summary = format!(
        "hardware loop: cycles {}..{} identify, {}..{} held out; {} cycles, {} deadline misses ({filled} cycles filled), {} lost replies, \
         {} torques clamped; joint tracking RMS {} (m, rad), tool {:.3} mm RMS",
        path.excite.0,
        path.excite.0 + path.excite.1,
        path.held.0,
        path.held.0 + path.held.1,
        st.cycles,
        st.deadline_misses,
        st.lost,
        st.torque_clamped,
        m.joint_rms
            .iter()
            .map(|e| format!("{e:.2e}"))
            .collect::<Vec<_>>()
            .join(", "),
        m.ws_rms * 1e3
    );
    Ok(HwLogs {
        log: cut(path.excite)?,
        held: cut(path.held)?,
        telemetry: String::from_utf8_lossy(&telemetry).into_owned(),
        summary,
    })
}

type Rows = Vec<SVector<f64, DOF>>;

/// Positions and torques (`torque` of each record) per cycle index, the gaps
/// of skipped cycles filled: positions linearly between the cycles either
/// side, the torque the nodes kept applying (the last one sent). Returns how
/// many cycles were filled.
fn per_cycle(
    records: &[CycleRecord<DOF>],
    torque: impl Fn(&CycleRecord<DOF>) -> SVector<f64, DOF>,
) -> (Rows, Rows, usize) {
    let mut q: Rows = Vec::with_capacity(records.len());
    let mut tau: Rows = Vec::with_capacity(records.len());
    let mut filled = 0;
    for r in records {
        let k = r.cycle as usize;
        if let (Some(q0), Some(t0)) = (q.last().copied(), tau.last().copied()) {
            let k0 = q.len() - 1;
            let gap = k.saturating_sub(k0);
            for i in 1..gap {
                let s = i as f64 / gap as f64;
                q.push(q0 + (r.q - q0) * s);
                tau.push(t0);
                filled += 1;
            }
        }
        q.push(r.q);
        tau.push(torque(r));
    }
    (q, tau, filled)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(cycle: u64, x: f64) -> CycleRecord<DOF> {
        CycleRecord {
            cycle,
            t: 0.0,
            wall: 0.0,
            q: SVector::repeat(x),
            v: SVector::zeros(),
            q_d: SVector::zeros(),
            v_d: SVector::zeros(),
            x: Default::default(),
            x_d: Default::default(),
            tau: SVector::repeat(10.0 * x),
            duty: [0; DOF],
            sent: Default::default(),
            sent_len: 0,
            lost: 0,
            busy_us: 0,
            late_us: 0,
        }
    }

    #[test]
    fn skipped_cycles_are_filled_positions_linearly_torque_held() {
        let (q, tau, filled) = per_cycle(&[rec(0, 0.0), rec(1, 1.0), rec(4, 4.0)], |r| r.tau);
        assert_eq!(filled, 2);
        assert_eq!(q.len(), 5);
        assert_eq!(q[2][0], 2.0);
        assert_eq!(q[3][0], 3.0);
        assert_eq!(tau[2][0], 10.0);
        assert_eq!(tau[3][0], 10.0);
        assert_eq!(tau[4][0], 40.0);
    }

    #[test]
    fn the_run_is_continuous_and_starts_and_ends_at_rest() {
        let m = Model::<DOF>::anat();
        let rest = SVector::from(anat_core::plan::ANAT_REST);
        let f = |phase: f64| {
            let mut a = DMatrix::zeros(DOF, 2);
            let mut b = DMatrix::zeros(DOF, 2);
            for j in 0..DOF {
                // Σ a = 0 and Σ l·b = 0: at rest at t = 0.
                a[(j, 0)] = 0.02 * phase;
                a[(j, 1)] = -0.02 * phase;
                b[(j, 0)] = 0.04;
                b[(j, 1)] = -0.02;
            }
            Fourier {
                period: 2.0,
                offset: vec![0.1, 0.3, 0.4, 0.6, 0.2],
                a,
                b,
            }
        };
        let (e, h) = (f(1.0), f(-1.0));
        let run = ExcitationRun::new(&m, &[5.0; DOF], rest, [(&e, 2), (&h, 1)], 1e-3);
        let total = run.duration();
        let s0 = run.sample(0.0);
        let s1 = run.sample(total + 1.0);
        assert!((s0.q - rest).norm() < 1e-12 && s0.v.norm() < 1e-12);
        assert!((s1.q - rest).norm() < 1e-12 && s1.v.norm() < 1e-12);
        // The excitation window samples the excitation itself.
        let t0 = run.excite.0 as f64 * 1e-3;
        let want = e.sample::<DOF>(0.3)[0];
        assert!((run.sample(t0 + 0.3).q - want).norm() < 1e-12);
        assert_eq!(run.excite.1, 4000);
        assert_eq!(run.held.1, 2000);
        // Continuous in position and velocity at 1 ms (no jump anywhere).
        let mut prev = run.sample(0.0);
        let mut k = 1;
        while k as f64 * 1e-3 <= total {
            let s = run.sample(k as f64 * 1e-3);
            assert!((s.q - prev.q).amax() < 2e-3, "jump in q at {k} ms");
            assert!((s.v - prev.v).amax() < 2e-2, "jump in v at {k} ms");
            prev = s;
            k += 1;
        }
    }
}
