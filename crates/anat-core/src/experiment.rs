//! The tracking loop of the paper's Fig. 2 — workspace trajectory → IK →
//! controller → plant → direct kinematics — with its metrics, plus the plan
//! check that rejects unreachable or too-fast trajectories before anything runs.

use crate::control::Controller;
use crate::data::Data;
use crate::error::{Error, Result};
use crate::ik::{damped_pseudo_inverse, Ik, IkConfig};
use crate::kinematics::{forward_kinematics, jacobian_from_poses};
use crate::model::Model;
use crate::rnea::rnea;
use crate::sim::Simulator;
use crate::trajectory::{Polyline, Trajectory};
use nalgebra::{SVector, Vector3};

/// One control period of a run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record<const N: usize> {
    /// Time \[s\].
    pub t: f64,
    /// True joint positions.
    pub q: SVector<f64, N>,
    /// True joint velocities.
    pub v: SVector<f64, N>,
    /// Desired positions.
    pub q_d: SVector<f64, N>,
    /// Desired velocities.
    pub v_d: SVector<f64, N>,
    /// Desired accelerations.
    pub a_d: SVector<f64, N>,
    /// Tool position from the true joints (direct kinematics) \[m\].
    pub x: Vector3<f64>,
    /// Desired tool position \[m\].
    pub x_d: Vector3<f64>,
    /// Commanded torque.
    pub tau: SVector<f64, N>,
    /// Sliding variables S_i.
    pub sliding: SVector<f64, N>,
}

/// Tracking metrics of a run (SI: metres, radians, N·m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Metrics<const N: usize> {
    /// Control periods run.
    pub steps: usize,
    /// RMS workspace error |x − x_d| \[m\].
    pub ws_rms: f64,
    /// Largest workspace error \[m\].
    pub ws_max: f64,
    /// RMS joint error per joint.
    pub joint_rms: SVector<f64, N>,
    /// Largest |joint error| per joint.
    pub joint_max: SVector<f64, N>,
    /// Largest |τ| per joint.
    pub peak_tau: SVector<f64, N>,
    /// Total variation Σ|τ_k − τ_{k−1}| per joint (a chattering measure).
    pub tau_tv: SVector<f64, N>,
    /// Largest |FK(q_d) − x_d| of the IK \[m\].
    pub ik_max_error: f64,
}

/// Accumulates [`Metrics`] without storing the run.
#[derive(Clone, Debug)]
pub struct MetricsAcc<const N: usize> {
    m: Metrics<N>,
    ws_sq: f64,
    joint_sq: SVector<f64, N>,
    prev_tau: Option<SVector<f64, N>>,
}

impl<const N: usize> Default for MetricsAcc<N> {
    fn default() -> Self {
        Self {
            m: Metrics {
                steps: 0,
                ws_rms: 0.0,
                ws_max: 0.0,
                joint_rms: SVector::zeros(),
                joint_max: SVector::zeros(),
                peak_tau: SVector::zeros(),
                tau_tv: SVector::zeros(),
                ik_max_error: 0.0,
            },
            ws_sq: 0.0,
            joint_sq: SVector::zeros(),
            prev_tau: None,
        }
    }
}

impl<const N: usize> MetricsAcc<N> {
    /// Add one record (and the IK's error at it).
    pub fn push(&mut self, r: &Record<N>, ik_error: f64) {
        let m = &mut self.m;
        m.steps += 1;
        let ew = (r.x - r.x_d).norm();
        self.ws_sq += ew * ew;
        m.ws_max = m.ws_max.max(ew);
        let e = r.q_d - r.q;
        self.joint_sq += e.component_mul(&e);
        m.joint_max = m.joint_max.zip_map(&e, |a, b| a.max(b.abs()));
        m.peak_tau = m.peak_tau.zip_map(&r.tau, |a, b| a.max(b.abs()));
        if let Some(p) = self.prev_tau {
            m.tau_tv += (r.tau - p).abs();
        }
        self.prev_tau = Some(r.tau);
        m.ik_max_error = m.ik_max_error.max(ik_error);
    }

    /// The metrics so far.
    pub fn finish(&self) -> Metrics<N> {
        let mut m = self.m;
        let n = m.steps.max(1) as f64;
        m.ws_rms = libm::sqrt(self.ws_sq / n);
        m.joint_rms = self.joint_sq.map(|s| libm::sqrt(s / n));
        m
    }
}

/// Runs the loop; owns the kinematics buffer for the direct-kinematics step.
#[derive(Clone, Debug)]
pub struct Runner<const N: usize> {
    data: Data<N>,
    dt: f64,
}

impl<const N: usize> Runner<N> {
    /// For `model`, at control period `dt` \[s\].
    pub fn new(model: &Model<N>, dt: f64) -> Self {
        Self {
            data: Data::new(model),
            dt,
        }
    }

    /// Number of control periods that cover `traj` (final sample included).
    pub fn steps_for<T: Trajectory + ?Sized>(&self, traj: &T) -> usize {
        libm::round(traj.duration() / self.dt) as usize + 1
    }

    /// One control period at step `k`: sample, IK, measure, control, record,
    /// apply. No allocation.
    #[allow(clippy::too_many_arguments)]
    pub fn step<C: Controller<N> + ?Sized, T: Trajectory + ?Sized>(
        &mut self,
        k: usize,
        model: &Model<N>,
        ctrl: &mut C,
        sim: &mut Simulator<N>,
        ik: &mut Ik<N>,
        traj: &T,
    ) -> Result<Record<N>> {
        let t = k as f64 * self.dt;
        let xs = traj.sample(t);
        let js = ik.step(model, &xs, self.dt)?;
        let meas = sim.measure();
        let out = ctrl.update(&meas.q, &meas.v, &js.q, &js.v, &js.a)?;
        forward_kinematics(model, &mut self.data, sim.q());
        let rec = Record {
            t,
            q: *sim.q(),
            v: *sim.v(),
            q_d: js.q,
            v_d: js.v,
            a_d: js.a,
            x: self.data.o_m_tip.trans,
            x_d: xs.x,
            tau: out.tau,
            sliding: out.sliding,
        };
        sim.step(&out.tau)?;
        Ok(rec)
    }

    /// The whole run: `on_step` sees every record (return `false` to stop early).
    #[allow(clippy::too_many_arguments)]
    pub fn run<C: Controller<N> + ?Sized, T: Trajectory + ?Sized>(
        &mut self,
        model: &Model<N>,
        ctrl: &mut C,
        sim: &mut Simulator<N>,
        ik: &mut Ik<N>,
        traj: &T,
        on_step: impl FnMut(&Record<N>) -> bool,
    ) -> Result<Metrics<N>> {
        let n = self.steps_for(traj);
        self.run_for(n, model, ctrl, sim, ik, traj, on_step)
    }

    /// [`Runner::run`] for `steps` control periods (past the trajectory's end
    /// the tool holds its last point).
    #[allow(clippy::too_many_arguments)]
    pub fn run_for<C: Controller<N> + ?Sized, T: Trajectory + ?Sized>(
        &mut self,
        steps: usize,
        model: &Model<N>,
        ctrl: &mut C,
        sim: &mut Simulator<N>,
        ik: &mut Ik<N>,
        traj: &T,
        mut on_step: impl FnMut(&Record<N>) -> bool,
    ) -> Result<Metrics<N>> {
        let mut acc = MetricsAcc::default();
        for k in 0..steps {
            let rec = self.step(k, model, ctrl, sim, ik, traj)?;
            acc.push(&rec, ik.status().position_error);
            if !on_step(&rec) {
                break;
            }
        }
        Ok(acc.finish())
    }
}

/// Summary of a checked plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanSummary {
    /// Largest IK position error \[m\].
    pub ik_max_error: f64,
    /// Smallest singular value of J met \[m\].
    pub sigma_min: f64,
    /// Largest |q̇_d| / velocity limit over joints and time.
    pub velocity_ratio: f64,
    /// Largest |τ needed| / effort limit over joints and time.
    pub torque_ratio: f64,
}

/// Tolerance above which the IK is judged unable to follow a target \[m\].
pub const UNREACHABLE_TOL: f64 = 1e-3;

/// Dry-run the IK over `traj` from `q0` and check reachability, position,
/// velocity and torque limits (torque from inverse dynamics plus viscous
/// friction of the planned motion). Nothing is simulated.
pub fn validate_plan<const N: usize>(
    model: &Model<N>,
    traj: &impl Trajectory,
    ik_cfg: IkConfig<N>,
    q0: SVector<f64, N>,
    dt: f64,
) -> Result<PlanSummary> {
    let mut ik = Ik::new(model, q0, ik_cfg)?;
    let mut data = Data::new(model);
    let mut s = PlanSummary {
        ik_max_error: 0.0,
        sigma_min: f64::INFINITY,
        velocity_ratio: 0.0,
        torque_ratio: 0.0,
    };
    let n = libm::round(traj.duration() / dt) as usize + 1;
    for k in 0..n {
        let t = k as f64 * dt;
        let xs = traj.sample(t);
        let js = ik.step(model, &xs, dt)?;
        let st = ik.status();
        if st.position_error > UNREACHABLE_TOL {
            return Err(Error::OutOfReach {
                t,
                x: xs.x.x,
                y: xs.x.y,
                z: xs.x.z,
                residual: st.position_error,
            });
        }
        s.ik_max_error = s.ik_max_error.max(st.position_error);
        s.sigma_min = s.sigma_min.min(st.sigma_min);
        let tau = *rnea(model, &mut data, &js.q, &js.v, &js.a) + model.damping.component_mul(&js.v);
        for i in 0..N {
            let l = &model.limits[i];
            let kind = &model.joints()[i];
            if js.q[i] < l.lower || js.q[i] > l.upper {
                let limit = if js.q[i] < l.lower { l.lower } else { l.upper };
                return Err(Error::LimitViolated {
                    t,
                    joint: i + 1,
                    quantity: "position",
                    value: js.q[i],
                    limit,
                    unit: kind.position_unit(),
                });
            }
            if js.v[i].abs() > l.velocity {
                return Err(Error::LimitViolated {
                    t,
                    joint: i + 1,
                    quantity: "velocity",
                    value: js.v[i],
                    limit: l.velocity,
                    unit: kind.velocity_unit(),
                });
            }
            if tau[i].abs() > l.effort {
                return Err(Error::LimitViolated {
                    t,
                    joint: i + 1,
                    quantity: "torque",
                    value: tau[i],
                    limit: l.effort,
                    unit: kind.effort_unit(),
                });
            }
            s.velocity_ratio = s.velocity_ratio.max(js.v[i].abs() / l.velocity);
            s.torque_ratio = s.torque_ratio.max(tau[i].abs() / l.effort);
        }
    }
    Ok(s)
}

/// Joint configuration that puts the tool at `x`, found by damped Newton steps
/// from `q_init` (staying close to it); [`Error::Unreachable`] if none within
/// `tol` \[m\].
pub fn solve_position<const N: usize>(
    model: &Model<N>,
    x: &Vector3<f64>,
    q_init: SVector<f64, N>,
    tol: f64,
) -> Result<SVector<f64, N>> {
    crate::error::check_finite("target", x.as_slice())?;
    model.require_tip()?;
    let mut data = Data::new(model);
    let mut q = q_init;
    let mut err = f64::INFINITY;
    const ITERS: usize = 200;
    for _ in 0..ITERS {
        forward_kinematics(model, &mut data, &q);
        let e = x - data.o_m_tip.trans;
        err = e.norm();
        if err <= tol {
            return Ok(q);
        }
        jacobian_from_poses(model, &mut data)?;
        let j = data.jacobian.fixed_rows::<3>(0).into_owned();
        let (jp, _, _) = damped_pseudo_inverse(&j, 0.05, 0.05)?;
        let step = jp * e;
        let scale = (0.2 / step.norm().max(1e-300)).min(1.0);
        q += step * scale;
        for i in 0..N {
            let l = &model.limits[i];
            q[i] = q[i].clamp(l.lower, l.upper);
        }
    }
    Err(Error::Unreachable {
        x: x.x,
        y: x.y,
        z: x.z,
        residual: err,
        iterations: ITERS,
    })
}

/// Rest posture of the ANAT experiment \[m, rad\]: [`crate::plan::ANAT_REST`].
pub fn anat_rest() -> SVector<f64, 5> {
    SVector::from(crate::plan::ANAT_REST)
}

/// The default experiment trajectory on the 5-DOF ANAT: the rectangle of
/// [`crate::plan::Shape::Rectangle`] from the tool position of [`anat_rest`],
/// [`crate::plan::DEFAULT_EDGE_TIME`] per edge, rest-to-rest at each corner.
pub fn anat_rectangle(model: &Model<5>, laps: u32) -> Result<Polyline> {
    crate::plan::rectangle(model, &anat_rest(), crate::plan::DEFAULT_EDGE_TIME, laps)
}
