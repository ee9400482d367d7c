//! One experiment, generic over the DOF: build the model, the trajectory and
//! the start posture, check the plan, then run the paper's loop (Fig. 2) for
//! one control law with per-step timing. The results leave here without their
//! DOF in the type, so reports and plots are plain code.

use crate::config::{
    ControllerKind, RobotSpec, Settings, TrajSpec, DEFAULT_LAPS, DEFAULT_ROBUST_K_FACTOR,
    DEFAULT_ROBUST_PHI_PRISMATIC, DEFAULT_ROBUST_PHI_REVOLUTE,
};
use crate::error::{AppError, AppResult};
use anat_core::control::{
    ComputedTorque, ControlOutput, Controller, Gains, Hierarchical, PdGravity, Robust, SlotineLi,
};
use anat_core::experiment::{
    anat_rectangle, anat_rest, solve_position, validate_plan, MetricsAcc, PlanSummary, Runner,
};
use anat_core::trajectory::polyline_from_csv;
use anat_core::{
    tip_position, with_dof, Circle, Data, Ik, IkConfig, Model, Polyline, Record, SimConfig,
    Simulator, Trajectory, UrdfModel, UrdfOptions, WorkspaceTrajectory,
};
use indicatif::ProgressBar;
use nalgebra::{SVector, Vector3};
use std::any::Any;
use std::time::Instant;

/// Memory a stored run may take (records and their flat copies) [bytes].
pub const MAX_STORED_BYTES: usize = 1 << 30;

/// One joint, for labels and units.
#[derive(Clone, Debug, PartialEq)]
pub struct JointInfo {
    /// URDF name.
    pub name: String,
    /// Prismatic (m, N) rather than revolute (rad, N·m).
    pub prismatic: bool,
}

impl JointInfo {
    /// SI unit of the position.
    pub fn unit(&self) -> &'static str {
        if self.prismatic {
            "m"
        } else {
            "rad"
        }
    }
    /// Unit of errors in tables and plots, and the factor from SI to it.
    pub fn err_unit(&self) -> (&'static str, f64) {
        if self.prismatic {
            ("mm", 1e3)
        } else {
            ("mrad", 1e3)
        }
    }
    /// Unit of the generalised force, for tables and plots.
    pub fn torque_unit(&self) -> &'static str {
        if self.prismatic {
            "N"
        } else {
            "N·m"
        }
    }
    /// Unit of the generalised force in a CSV column name (ASCII).
    pub fn torque_unit_ascii(&self) -> &'static str {
        if self.prismatic {
            "N"
        } else {
            "Nm"
        }
    }
}

/// Tracking metrics of a run, SI (m, rad, N·m), DOF-free.
#[derive(Clone, Debug, PartialEq)]
pub struct RunMetrics {
    /// Control periods run.
    pub steps: usize,
    /// RMS of |x − x_d| [m].
    pub ws_rms: f64,
    /// Largest |x − x_d| [m].
    pub ws_max: f64,
    /// RMS joint error per joint.
    pub joint_rms: Vec<f64>,
    /// Largest |joint error| per joint.
    pub joint_max: Vec<f64>,
    /// Largest |τ| per joint.
    pub peak_tau: Vec<f64>,
    /// Σ|τ_k − τ_{k−1}| per joint.
    pub tau_tv: Vec<f64>,
    /// Largest IK error |FK(q_d) − x_d| [m].
    pub ik_max_error: f64,
}

/// Wall-clock timing of a run.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Timing {
    /// Mean time of one control period (IK, measurement, control law, direct
    /// kinematics, plant integration) [µs].
    pub step_mean_us: f64,
    /// Median of that time [µs] (robust to preemption on a loaded machine).
    pub step_median_us: f64,
    /// Largest such time [µs].
    pub step_max_us: f64,
    /// Mean time of the control law's `update` alone [µs].
    pub update_mean_us: f64,
    /// Median of that time [µs].
    pub update_median_us: f64,
    /// Largest such time [µs].
    pub update_max_us: f64,
    /// Wall time of the whole run [s].
    pub wall_s: f64,
}

/// A finished run without its DOF in the type. Time series are row-major
/// (`q[k * dof + i]`); empty when the run was not stored.
#[derive(Clone, Debug)]
pub struct RunResult {
    /// The control law.
    pub controller: &'static str,
    /// Joints.
    pub joints: Vec<JointInfo>,
    /// Time [s].
    pub t: Vec<f64>,
    /// Measured (true) joint positions.
    pub q: Vec<f64>,
    /// Desired joint positions.
    pub q_d: Vec<f64>,
    /// Commanded torques.
    pub tau: Vec<f64>,
    /// Tool position [m].
    pub x: Vec<[f64; 3]>,
    /// Desired tool position [m].
    pub x_d: Vec<[f64; 3]>,
    /// Metrics.
    pub metrics: RunMetrics,
    /// Timing.
    pub timing: Timing,
    /// Plant mismatch of the run [fraction].
    pub mismatch: f64,
}

impl RunResult {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }
    /// Number of stored samples.
    pub fn len(&self) -> usize {
        self.t.len()
    }
}

/// A checked plan: model, trajectory, start, gains. Shared by every run.
#[derive(Clone, Debug)]
pub struct Plan<const N: usize> {
    /// The controllers' model (the plant is derived from it with the mismatch).
    pub model: Model<N>,
    /// The workspace trajectory.
    pub traj: WorkspaceTrajectory,
    /// Start posture (at rest).
    pub q0: SVector<f64, N>,
    /// IK settings.
    pub ik_cfg: IkConfig<N>,
    /// Gains of hierarchical, pd_gravity, slotine_li.
    pub gains: Gains<N>,
    /// Robust term of hierarchical_robust.
    pub robust: Robust<N>,
    /// Computed-torque natural frequency [rad/s].
    pub wn: f64,
    /// Control periods to run.
    pub steps: usize,
    /// Laps of the trajectory.
    pub laps: u32,
    /// Duration of one lap [s].
    pub lap_time: f64,
    /// Simulated time [s].
    pub duration: f64,
    /// Result of the plan check.
    pub summary: PlanSummary,
    /// Joints.
    pub joints: Vec<JointInfo>,
}

/// Work to do on a model whose DOF is known only at run time.
pub trait DofTask {
    /// What the work returns.
    type Output;
    /// Do it with the DOF `N` in the type.
    fn run<const N: usize>(self, model: Model<N>) -> AppResult<Self::Output>;
}

/// Build the robot model and run `task` on it with its DOF as a const generic.
pub fn with_model<T: DofTask>(robot: &RobotSpec, task: T) -> AppResult<T::Output> {
    match robot {
        RobotSpec::Anat { q6, q7 } => {
            let model = Model::<5>::anat_locked(*q6, *q7)
                .map_err(|e| AppError::input(format!("embedded ANAT model: {e}")))?;
            task.run(model)
        }
        RobotSpec::Urdf { path, tip, locks } => {
            let mut opts = UrdfOptions::default();
            if let Some(t) = tip {
                opts = opts.with_tip(t);
            }
            for (j, v) in locks {
                opts = opts.lock(j, *v);
            }
            let urdf =
                UrdfModel::from_file(path, &opts).map_err(|e| AppError::input(e.to_string()))?;
            let n = urdf.dof();
            let built = with_dof!(n, N => {
                let model = urdf
                    .build::<N>()
                    .map_err(|e| AppError::input(format!("{}: {e}", path.display())))?;
                task.run(model)
            });
            built.unwrap_or_else(|| {
                Err(AppError::input(format!(
                    "{}: {n} active joints after locking; 1 to 12 are supported (lock joints with --lock)",
                    path.display()
                )))
            })
        }
    }
}

fn vector<const N: usize>(what: &str, v: &[f64]) -> AppResult<SVector<f64, N>> {
    if v.len() != N {
        return Err(AppError::input(format!(
            "{what} has {} values, but the model has {N} joints",
            v.len()
        )));
    }
    Ok(SVector::from_column_slice(v))
}

/// Edges of the experiment rectangle: 0.10 m along −x, then 0.08 m in a plane
/// tilted 30° from horizontal (as `anat_core::experiment::anat_rectangle`).
fn rectangle_edges() -> (Vector3<f64>, Vector3<f64>) {
    let tilt = 30f64.to_radians();
    (
        Vector3::new(-0.10, 0.0, 0.0),
        Vector3::new(0.0, -tilt.cos(), tilt.sin()) * 0.08,
    )
}

/// Radius of the circle trajectory [m].
pub const CIRCLE_RADIUS: f64 = 0.04;
/// Length of the line trajectory [m].
pub const LINE_LENGTH: f64 = 0.10;

fn build_trajectory<const N: usize>(
    model: &Model<N>,
    s: &Settings,
    q_rest: &SVector<f64, N>,
    is_anat_default: bool,
    laps: u32,
) -> AppResult<WorkspaceTrajectory> {
    let start = tip_position(model, &mut Data::new(model), q_rest);
    let e = s.edge_time;
    let bad = |err: anat_core::Error| AppError::input(format!("trajectory: {err}"));
    Ok(match &s.trajectory {
        TrajSpec::Rectangle => {
            let m5 = (model as &dyn Any).downcast_ref::<Model<5>>();
            let poly = match m5 {
                // The core's definition of the paper's experiment, retimed.
                Some(m5) if is_anat_default => {
                    let rect = anat_rectangle(m5, 1).map_err(bad)?;
                    Polyline::new(rect.points(), &[e; 4], laps).map_err(bad)?
                }
                _ => {
                    let (e1, e2) = rectangle_edges();
                    Polyline::rectangle(start, e1, e2, (e, e), laps).map_err(bad)?
                }
            };
            WorkspaceTrajectory::Polyline(poly)
        }
        TrajSpec::Line => WorkspaceTrajectory::Polyline(
            Polyline::line(start, start + Vector3::new(-LINE_LENGTH, 0.0, 0.0), e, laps)
                .map_err(bad)?,
        ),
        TrajSpec::Circle => WorkspaceTrajectory::Circle(
            Circle::new(
                start,
                Vector3::x(),
                Vector3::z(),
                CIRCLE_RADIUS,
                4.0 * e,
                laps,
            )
            .map_err(bad)?,
        ),
        TrajSpec::Csv { path, text } => {
            WorkspaceTrajectory::Polyline(polyline_from_csv(text, laps).map_err(|m| {
                AppError::input(format!("trajectory file `{}`: {m}", path.display()))
            })?)
        }
    })
}

/// Resolve gains, start posture and trajectory for `model`, and check the plan
/// with the core's `validate_plan` (reachability, joint, velocity and torque
/// limits) before anything runs.
pub fn plan<const N: usize>(model: Model<N>, s: &Settings) -> AppResult<Plan<N>> {
    let is_anat = matches!(s.robot, RobotSpec::Anat { .. });
    let joints: Vec<JointInfo> = (0..N)
        .map(|i| JointInfo {
            name: model.joint_names()[i].as_str().to_string(),
            prismatic: !model.joints()[i].is_revolute(),
        })
        .collect();

    let paper = Gains::paper();
    let (kp, kd) = match (&s.kp, &s.kd, is_anat && N == 5) {
        (Some(kp), Some(kd), _) => (kp.clone(), kd.clone()),
        (kp, kd, true) => (
            kp.clone().unwrap_or_else(|| paper.kp.as_slice().to_vec()),
            kd.clone().unwrap_or_else(|| paper.kd.as_slice().to_vec()),
        ),
        _ => {
            return Err(AppError::input(format!(
                "the paper's gains are for the 5-DOF ANAT; give --kp and --kd with {N} values each"
            )))
        }
    };
    let gains = Gains::new(vector("--kp", &kp)?, vector("--kd", &kd)?)
        .map_err(|e| AppError::input(format!("gains: {e}")))?;

    let coulomb = *model.coulomb();
    let robust = Robust {
        k: match &s.robust_k {
            Some(k) => vector("--robust-k", k)?,
            None => coulomb * DEFAULT_ROBUST_K_FACTOR,
        },
        phi: match &s.robust_phi {
            Some(p) => vector("--robust-phi", p)?,
            None => SVector::from_fn(|i, _| {
                if joints[i].prismatic {
                    DEFAULT_ROBUST_PHI_PRISMATIC
                } else {
                    DEFAULT_ROBUST_PHI_REVOLUTE
                }
            }),
        },
    };
    // Check the robust term now (bad values are input errors).
    Hierarchical::new(&model, gains)
        .with_robust(robust)
        .map_err(|e| AppError::input(format!("robust term: {e}")))?;
    ComputedTorque::critically_damped(&model, s.wn)
        .map_err(|e| AppError::input(format!("--wn: {e}")))?;

    let default_rest = if is_anat && N == 5 {
        SVector::from_column_slice(anat_rest().as_slice())
    } else {
        SVector::zeros()
    };
    let q_rest = match &s.q_rest {
        Some(q) => vector("--q-rest", q)?,
        None => default_rest,
    };
    model
        .check_position_limits(&q_rest)
        .map_err(|e| AppError::input(format!("--q-rest: {e}")))?;
    let is_anat_default = is_anat && q_rest == default_rest;

    // Lap time from a one-lap trajectory, then the laps that cover --duration.
    let one = build_trajectory(&model, s, &q_rest, is_anat_default, 1)?;
    let lap_time = one.duration();
    // A waypoint path that does not end where it starts cannot be repeated
    // (the next lap would jump back to the start).
    let open = match &one {
        WorkspaceTrajectory::Polyline(p) => {
            let pts = p.points();
            (pts[pts.len() - 1] - pts[0]).norm() > 1e-9
        }
        WorkspaceTrajectory::Circle(_) => false,
    };
    let laps = match (s.laps, s.duration) {
        (Some(l), _) if open && l > 1 => {
            return Err(AppError::input(format!(
                "the waypoint path of {} does not end where it starts, so it cannot be repeated: use --laps 1 or add the start as the last row",
                s.trajectory.name()
            )))
        }
        (Some(l), _) => l,
        (None, _) if open => 1,
        (None, Some(d)) => ((d / lap_time - 1e-9).ceil().max(1.0)) as u32,
        (None, None) => DEFAULT_LAPS,
    };
    let traj = build_trajectory(&model, s, &q_rest, is_anat_default, laps)?;

    let q0 = match &s.trajectory {
        TrajSpec::Csv { path, .. } => {
            let x0 = traj.sample(0.0).x;
            solve_position(&model, &x0, q_rest, 1e-9).map_err(|e| {
                AppError::Plan(format!(
                    "first waypoint of `{}` cannot be reached: {e}",
                    path.display()
                ))
            })?
        }
        _ => q_rest,
    };
    let ik_cfg = IkConfig::new(q_rest);
    let dt = s.sim.control_dt;
    let summary = validate_plan(&model, &traj, ik_cfg, q0, dt)
        .map_err(|e| AppError::Plan(format!("{} trajectory: {e}", s.trajectory.name())))?;

    let duration = s.duration.unwrap_or(traj.duration());
    let steps = (duration / dt).round() as usize + 1;
    Ok(Plan {
        model,
        traj,
        q0,
        ik_cfg,
        gains,
        robust,
        wn: s.wn,
        steps,
        laps,
        lap_time,
        duration,
        summary,
        joints,
    })
}

fn controller<const N: usize>(
    kind: ControllerKind,
    plan: &Plan<N>,
) -> AppResult<Box<dyn Controller<N>>> {
    let m = &plan.model;
    let bad = |e: anat_core::Error| AppError::input(format!("{}: {e}", kind.name()));
    Ok(match kind {
        ControllerKind::Hierarchical => Box::new(Hierarchical::new(m, plan.gains)),
        ControllerKind::HierarchicalRobust => Box::new(
            Hierarchical::new(m, plan.gains)
                .with_robust(plan.robust)
                .map_err(bad)?,
        ),
        ControllerKind::PdGravity => Box::new(PdGravity::new(m, plan.gains)),
        ControllerKind::ComputedTorque => {
            Box::new(ComputedTorque::critically_damped(m, plan.wn).map_err(bad)?)
        }
        ControllerKind::SlotineLi => Box::new(SlotineLi::new(m, plan.gains)),
        ControllerKind::All => return Err(AppError::input("`all` is not a single controller")),
    })
}

/// Times the wrapped controller's `update` alone.
struct Timed<'a, const N: usize> {
    inner: &'a mut dyn Controller<N>,
    /// Duration of each call [ns]; capacity reserved up front, never grown.
    ns: Vec<u32>,
}

impl<const N: usize> Controller<N> for Timed<'_, N> {
    fn name(&self) -> &'static str {
        self.inner.name()
    }

    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> anat_core::Result<ControlOutput<N>> {
        let t0 = Instant::now();
        let out = self.inner.update(q, v, q_d, v_d, a_d);
        let ns = t0.elapsed().as_nanos().min(u32::MAX as u128) as u32;
        if self.ns.len() < self.ns.capacity() {
            self.ns.push(ns);
        }
        out
    }
}

/// Mean, median and largest of durations in ns, in µs (sorts `ns`).
fn stats_us(ns: &mut [u32]) -> (f64, f64, f64) {
    if ns.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let mean = ns.iter().map(|&x| x as f64).sum::<f64>() / ns.len() as f64;
    ns.sort_unstable();
    let median = ns[ns.len() / 2] as f64;
    let max = ns[ns.len() - 1] as f64;
    (mean / 1e3, median / 1e3, max / 1e3)
}

/// Progress is reported every this many control periods.
pub const PROGRESS_TICK: usize = 500;

/// Run `kind` on `plan` with simulator `cfg`. `store`: keep every record (for
/// CSV and plots). `progress`: advanced by the number of control periods.
pub fn run<const N: usize>(
    plan: &Plan<N>,
    kind: ControllerKind,
    cfg: SimConfig,
    store: bool,
    progress: Option<&ProgressBar>,
) -> AppResult<RunResult> {
    let wall = Instant::now();
    let per_step = std::mem::size_of::<Record<N>>() + (3 * N + 7) * std::mem::size_of::<f64>();
    let max_steps = MAX_STORED_BYTES / per_step;
    if store && plan.steps > max_steps {
        return Err(AppError::input(format!(
            "{} control periods is more than the {max_steps} this command keeps in memory \
             ({} MiB); shorten --duration (`sweep` stores nothing)",
            plan.steps,
            MAX_STORED_BYTES >> 20
        )));
    }
    let m = &plan.model;
    let mut ctl = controller(kind, plan)?;
    let name = ctl.name();
    let mut timed = Timed {
        inner: ctl.as_mut(),
        ns: Vec::with_capacity(plan.steps),
    };
    let mut step_ns: Vec<u32> = Vec::with_capacity(plan.steps);
    let mut sim =
        Simulator::new(m, cfg, plan.q0).map_err(|e| AppError::input(format!("simulator: {e}")))?;
    let mut ik = Ik::new(m, plan.q0, plan.ik_cfg)
        .map_err(|e| AppError::input(format!("inverse kinematics: {e}")))?;
    let dt = cfg.control_dt;
    let mut runner = Runner::new(m, dt);
    let mut records: Vec<Record<N>> = Vec::with_capacity(if store { plan.steps } else { 0 });
    let mut acc = MetricsAcc::default();
    for k in 0..plan.steps {
        let t0 = Instant::now();
        let rec = runner
            .step(k, m, &mut timed, &mut sim, &mut ik, &plan.traj)
            .map_err(|e| {
                AppError::runtime(format!(
                    "{name} (mismatch {} %) at t = {:.3} s: {e}",
                    crate::report::pct(cfg.mismatch),
                    k as f64 * dt
                ))
            })?;
        step_ns.push(t0.elapsed().as_nanos().min(u32::MAX as u128) as u32);
        acc.push(&rec, ik.status().position_error);
        if store {
            records.push(rec);
        }
        if let Some(pb) = progress {
            if (k + 1) % PROGRESS_TICK == 0 {
                pb.inc(PROGRESS_TICK as u64);
            }
        }
    }
    if let Some(pb) = progress {
        pb.inc((plan.steps % PROGRESS_TICK) as u64);
    }
    let (step_mean_us, step_median_us, step_max_us) = stats_us(&mut step_ns);
    let (update_mean_us, update_median_us, update_max_us) = stats_us(&mut timed.ns);
    let timing = Timing {
        step_mean_us,
        step_median_us,
        step_max_us,
        update_mean_us,
        update_median_us,
        update_max_us,
        wall_s: 0.0,
    };
    let mt = acc.finish();
    let metrics = RunMetrics {
        steps: mt.steps,
        ws_rms: mt.ws_rms,
        ws_max: mt.ws_max,
        joint_rms: mt.joint_rms.as_slice().to_vec(),
        joint_max: mt.joint_max.as_slice().to_vec(),
        peak_tau: mt.peak_tau.as_slice().to_vec(),
        tau_tv: mt.tau_tv.as_slice().to_vec(),
        ik_max_error: mt.ik_max_error,
    };
    let k = records.len();
    let mut res = RunResult {
        controller: name,
        joints: plan.joints.clone(),
        t: Vec::with_capacity(k),
        q: Vec::with_capacity(k * N),
        q_d: Vec::with_capacity(k * N),
        tau: Vec::with_capacity(k * N),
        x: Vec::with_capacity(k),
        x_d: Vec::with_capacity(k),
        metrics,
        timing,
        mismatch: cfg.mismatch,
    };
    for r in &records {
        res.t.push(r.t);
        res.q.extend_from_slice(r.q.as_slice());
        res.q_d.extend_from_slice(r.q_d.as_slice());
        res.tau.extend_from_slice(r.tau.as_slice());
        res.x.push([r.x.x, r.x.y, r.x.z]);
        res.x_d.push([r.x_d.x, r.x_d.y, r.x_d.z]);
    }
    res.timing.wall_s = wall.elapsed().as_secs_f64();
    Ok(res)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{ExperimentArgs, DEFAULT_CONTROLLERS};

    fn settings(extra: ExperimentArgs) -> Settings {
        extra.resolve(&DEFAULT_CONTROLLERS).unwrap().0
    }

    #[test]
    fn own_rectangle_matches_the_cores_experiment() {
        let m = Model::<5>::anat();
        let core = anat_rectangle(&m, 2).unwrap();
        let s = settings(ExperimentArgs::default());
        let p = plan(m.clone(), &s).unwrap();
        // Same waypoints through the core's function and through our own geometry.
        let mine = build_trajectory(&m, &s, &anat_rest(), false, 2).unwrap();
        for k in 0..=160 {
            let t = k as f64 * 0.1;
            let a = core.sample(t).x;
            assert!((p.traj.sample(t).x - a).norm() < 1e-12);
            assert!((mine.sample(t).x - a).norm() < 1e-12, "t = {t}");
        }
        assert_eq!(p.steps, 16_001);
        assert_eq!(p.laps, 2);
    }

    #[test]
    fn duration_picks_enough_laps() {
        let s = settings(ExperimentArgs {
            duration: Some(9.0),
            ..Default::default()
        });
        let p = plan(Model::<5>::anat(), &s).unwrap();
        assert_eq!(p.laps, 2);
        assert_eq!(p.steps, 9_001);
    }

    #[test]
    fn timing_adapter_and_short_run() {
        let s = settings(ExperimentArgs {
            duration: Some(0.2),
            ..Default::default()
        });
        let p = plan(Model::<5>::anat(), &s).unwrap();
        let r = run(&p, ControllerKind::Hierarchical, s.sim, true, None).unwrap();
        assert_eq!(r.len(), 201);
        assert_eq!(r.q.len(), 201 * 5);
        assert!(r.timing.update_mean_us > 0.0);
        assert!(r.timing.step_mean_us >= r.timing.update_mean_us);
        assert_eq!(r.controller, "hierarchical");
    }
}
