//! The simulated plant: ABA forward dynamics with viscous and Coulomb friction,
//! RK4 at the plant rate, torque held (zero-order hold) over each control
//! period, quantised encoders, filtered-difference velocity, torque saturation,
//! model mismatch and seeded noise.

use crate::aba::aba;
use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::{check_finite, Error, Result};
use crate::friction;
use crate::model::ModelOf;
use crate::rng::SplitMix64;
use nalgebra::{Const, DefaultAllocator, SVector, U1};

/// Most plant steps per control period a [`SimConfig`] may ask for.
pub const MAX_SUBSTEPS: usize = 10_000;

/// Simulator settings, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimConfig {
    /// Plant integration step \[s\] (RK4).
    pub plant_dt: f64,
    /// Control period \[s\]; torque is held constant over it.
    pub control_dt: f64,
    /// Encoder resolution of revolute joints \[counts/rev\]; `None` = exact.
    pub counts_per_rev: Option<f64>,
    /// Encoder resolution of prismatic joints \[counts/m\]; `None` = exact.
    pub counts_per_m: Option<f64>,
    /// Cut-off of the first-order filter on differentiated position \[Hz\];
    /// `None` = the controller sees the true velocity.
    pub velocity_cutoff_hz: Option<f64>,
    /// Coulomb friction in the plant (`false`: the plant has none, whatever
    /// the model says; the model-based laws compensate the model's).
    pub coulomb: bool,
    /// Velocity scale of the smooth Coulomb model \[rad/s or m/s\].
    pub coulomb_v_eps: f64,
    /// Clamp commanded torque to the URDF effort limits.
    pub saturate: bool,
    /// Standard deviation of an additive torque disturbance, per control period
    /// \[N·m or N\], seeded.
    pub torque_noise: f64,
    /// Plant masses and inertias are `(1 + mismatch)` × the controller's model.
    pub mismatch: f64,
    /// Seed of every random draw.
    pub seed: u64,
}

impl SimConfig {
    /// Exact sensing, no saturation, no noise, no mismatch: the plant is the
    /// controller's model, friction included (viscous and smooth Coulomb,
    /// which the model-based laws compensate).
    pub fn ideal() -> Self {
        Self {
            plant_dt: 1e-4,
            control_dt: 1e-3,
            counts_per_rev: None,
            counts_per_m: None,
            velocity_cutoff_hz: None,
            coulomb: true,
            coulomb_v_eps: friction::COULOMB_V_EPS,
            saturate: false,
            torque_noise: 0.0,
            mismatch: 0.0,
            seed: 1,
        }
    }

    /// What a bench setup looks like: 40 000 counts/rev at the joint (10 000-line
    /// encoder ×4), 1 µm on the lift, velocity by differentiation filtered at
    /// 100 Hz, saturation at the effort limits,
    /// 0.005 N·m torque noise (0.05 N on the lift is scaled by the same factor).
    pub fn realistic() -> Self {
        Self {
            counts_per_rev: Some(40_000.0),
            counts_per_m: Some(1e6),
            velocity_cutoff_hz: Some(100.0),
            saturate: true,
            torque_noise: 0.005,
            ..Self::ideal()
        }
    }

    /// A named preset: `ideal` or `realistic`.
    pub fn preset(name: &str) -> Option<Self> {
        match name {
            "ideal" => Some(Self::ideal()),
            "realistic" => Some(Self::realistic()),
            _ => None,
        }
    }

    fn validate(&self) -> Result<usize> {
        let pos = |what: &'static str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::OutOfRange {
                    what,
                    value: v,
                    expected: "finite and > 0",
                })
            }
        };
        pos("plant_dt", self.plant_dt)?;
        pos("control_dt", self.control_dt)?;
        pos("coulomb_v_eps", self.coulomb_v_eps)?;
        if let Some(c) = self.counts_per_rev {
            pos("counts_per_rev", c)?;
        }
        if let Some(c) = self.counts_per_m {
            pos("counts_per_m", c)?;
        }
        if let Some(c) = self.velocity_cutoff_hz {
            pos("velocity_cutoff_hz", c)?;
        }
        if !(self.torque_noise.is_finite() && self.torque_noise >= 0.0) {
            return Err(Error::OutOfRange {
                what: "torque_noise",
                value: self.torque_noise,
                expected: ">= 0",
            });
        }
        if !(self.mismatch.is_finite() && self.mismatch > -1.0) {
            return Err(Error::OutOfRange {
                what: "mismatch",
                value: self.mismatch,
                expected: "> -1",
            });
        }
        let ratio = self.control_dt / self.plant_dt;
        let sub = libm::round(ratio);
        if sub > MAX_SUBSTEPS as f64 {
            return Err(Error::OutOfRange {
                what: "control_dt / plant_dt",
                value: ratio,
                expected: "at most 10000 plant steps per control period",
            });
        }
        if sub < 1.0 || (ratio - sub).abs() > 1e-9 * ratio {
            return Err(Error::OutOfRange {
                what: "control_dt / plant_dt",
                value: ratio,
                expected: "a whole number >= 1",
            });
        }
        Ok(sub as usize)
    }
}

/// What the controller sees, for `D` joints.
#[derive(Clone, Debug, PartialEq)]
pub struct MeasurementOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Measured (quantised) positions.
    pub q: VecD<D>,
    /// Estimated velocities.
    pub v: VecD<D>,
}

/// A [`MeasurementOf`] `N` joints fixed at compile time.
pub type Measurement<const N: usize> = MeasurementOf<Const<N>>;

impl<const N: usize> Copy for MeasurementOf<Const<N>> {}

impl<D: Dof> MeasurementOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// All zero, for `dim` joints: the buffer [`SimulatorOf::measure_into`] fills.
    pub fn zeros(dim: D) -> Self {
        Self {
            q: VecD::<D>::zeros_generic(dim, U1),
            v: VecD::<D>::zeros_generic(dim, U1),
        }
    }
}

/// The RK4 step's buffers, sized once with the simulator.
#[derive(Clone, Debug)]
struct Rk4<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Torque held over the period.
    u: VecD<D>,
    q: VecD<D>,
    v: VecD<D>,
    /// Stage position.
    qs: VecD<D>,
    /// Stage velocities k2q, k3q, k4q (k1q is `v`).
    kq: [VecD<D>; 3],
    /// Stage accelerations k1v … k4v.
    kv: [VecD<D>; 4],
    /// `u − friction` of a stage.
    rhs: VecD<D>,
}

/// The simulated robot, of `D` joints: [`Simulator<N>`] on the stack,
/// `SimulatorOf<Dyn>` sized once at construction; [`SimulatorOf::step`] and
/// [`SimulatorOf::measure_into`] never allocate.
#[derive(Clone, Debug)]
pub struct SimulatorOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    plant: ModelOf<D>,
    data: DataOf<D>,
    cfg: SimConfig,
    substeps: usize,
    rng: SplitMix64,
    q: VecD<D>,
    v: VecD<D>,
    t: f64,
    q_meas_prev: VecD<D>,
    v_filt: VecD<D>,
    applied: VecD<D>,
    rk: Rk4<D>,
}

/// A [`SimulatorOf`] of `N` joints fixed at compile time.
pub type Simulator<const N: usize> = SimulatorOf<Const<N>>;

impl<D: Dof> SimulatorOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// A plant built from `model` with the config's mismatch, at rest at `q0`.
    pub fn new(model: &ModelOf<D>, cfg: SimConfig, q0: VecD<D>) -> Result<Self> {
        let scale = VecD::<D>::from_element_generic(model.dim(), U1, cfg.mismatch);
        let plant = model.with_scaled_inertia(&scale)?;
        Self::with_plant(plant, cfg, q0)
    }

    /// With an explicit plant model (e.g. one with a payload).
    pub fn with_plant(plant: ModelOf<D>, cfg: SimConfig, q0: VecD<D>) -> Result<Self> {
        let substeps = cfg.validate()?;
        plant.check_len("q0", q0.len())?;
        check_finite("q0", q0.as_slice())?;
        let z = plant.zero_vector();
        let rk = Rk4 {
            u: z.clone(),
            q: z.clone(),
            v: z.clone(),
            qs: z.clone(),
            kq: [z.clone(), z.clone(), z.clone()],
            kv: [z.clone(), z.clone(), z.clone(), z.clone()],
            rhs: z.clone(),
        };
        let mut s = Self {
            data: DataOf::new(&plant),
            plant,
            cfg,
            substeps,
            rng: SplitMix64::new(cfg.seed),
            q: q0,
            v: z.clone(),
            t: 0.0,
            q_meas_prev: z.clone(),
            v_filt: z.clone(),
            applied: z,
            rk,
        };
        let mut qm = s.q.clone();
        s.quantise(&mut qm);
        s.q_meas_prev = qm;
        Ok(s)
    }

    /// Set the true state (and reset the velocity estimator to it). `q` and
    /// `v` have the plant's joint count (else [`Error::DimensionMismatch`]).
    pub fn try_set_state(&mut self, q: VecD<D>, v: VecD<D>) -> Result<()> {
        self.plant.check_len("q", q.len())?;
        self.plant.check_len("v", v.len())?;
        let mut qm = q.clone();
        self.quantise(&mut qm);
        self.q_meas_prev = qm;
        self.q = q;
        self.v_filt = v.clone();
        self.v = v;
        Ok(())
    }

    /// Set the velocity estimator's state: the last position reading and the
    /// filter's output (what [`SimulatorOf::set_state`] resets to `q`, `v`).
    pub fn set_estimator(&mut self, q_prev: VecD<D>, v_filt: VecD<D>) {
        self.q_meas_prev = q_prev;
        self.v_filt = v_filt;
    }

    /// True positions.
    pub fn q(&self) -> &VecD<D> {
        &self.q
    }
    /// True velocities.
    pub fn v(&self) -> &VecD<D> {
        &self.v
    }
    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.t
    }
    /// The plant model.
    pub fn plant(&self) -> &ModelOf<D> {
        &self.plant
    }
    /// The config.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// Torque applied during the last period (after saturation and noise).
    pub fn applied_torque(&self) -> &VecD<D> {
        &self.applied
    }

    /// Quantise `q` in place to the encoder resolution.
    fn quantise(&self, q: &mut VecD<D>) {
        for i in 0..q.len() {
            let res = if self.plant.joints[i].is_revolute() {
                self.cfg.counts_per_rev.map(|c| core::f64::consts::TAU / c)
            } else {
                self.cfg.counts_per_m.map(|c| 1.0 / c)
            };
            if let Some(r) = res {
                q[i] = libm::floor(q[i] / r) * r;
            }
        }
    }

    /// Sensor reading at the current instant. Call once per control period:
    /// the velocity estimate differentiates successive readings. (Allocates
    /// its result for `Dyn`; [`SimulatorOf::measure_into`] does not.)
    pub fn measure(&mut self) -> MeasurementOf<D> {
        let mut m = MeasurementOf::zeros(self.plant.dim());
        self.measure_into(&mut m);
        m
    }

    /// [`SimulatorOf::measure`] into `out` (of the plant's joint count: the
    /// buffer of [`MeasurementOf::zeros`]), allocation-free.
    pub fn measure_into(&mut self, out: &mut MeasurementOf<D>) {
        out.q.copy_from(&self.q);
        self.quantise(&mut out.q);
        match self.cfg.velocity_cutoff_hz {
            None => out.v.copy_from(&self.v),
            Some(fc) => {
                let dt = self.cfg.control_dt;
                let alpha = dt / (dt + 1.0 / (core::f64::consts::TAU * fc));
                for i in 0..out.q.len() {
                    let raw = (out.q[i] - self.q_meas_prev[i]) / dt;
                    self.v_filt[i] += (raw - self.v_filt[i]) * alpha;
                }
                out.v.copy_from(&self.v_filt);
            }
        }
        self.q_meas_prev.copy_from(&out.q);
    }

    /// Apply `tau` for one control period (RK4 substeps). Returns an error,
    /// leaving the state unchanged, if `tau` is not finite (or of another
    /// length than the plant's joint count) or the plant diverges.
    pub fn step(&mut self, tau: &VecD<D>) -> Result<()> {
        let n = self.plant.dof();
        self.plant.check_len("tau", tau.len())?;
        check_finite("tau", tau.as_slice())?;
        let rk = &mut self.rk;
        rk.u.copy_from(tau);
        if self.cfg.saturate {
            for i in 0..n {
                let lim = self.plant.limits[i].effort;
                rk.u[i] = rk.u[i].clamp(-lim, lim);
            }
        }
        if self.cfg.torque_noise > 0.0 {
            for i in 0..n {
                let scale = if self.plant.joints[i].is_revolute() {
                    1.0
                } else {
                    10.0
                };
                rk.u[i] += self.rng.normal() * self.cfg.torque_noise * scale;
            }
        }
        let h = self.cfg.plant_dt;
        let (plant, data, cfg) = (&self.plant, &mut self.data, &self.cfg);
        rk.q.copy_from(&self.q);
        rk.v.copy_from(&self.v);
        for _ in 0..self.substeps {
            let Rk4 {
                u,
                q,
                v,
                qs,
                kq,
                kv,
                rhs,
            } = &mut *rk;
            let [k2q, k3q, k4q] = kq;
            let [k1v, k2v, k3v, k4v] = kv;
            accel(plant, data, cfg, q, v, u, rhs, k1v);
            // k1q = v.
            for i in 0..n {
                k2q[i] = v[i] + k1v[i] * (h / 2.0);
                qs[i] = q[i] + v[i] * (h / 2.0);
            }
            accel(plant, data, cfg, qs, k2q, u, rhs, k2v);
            for i in 0..n {
                k3q[i] = v[i] + k2v[i] * (h / 2.0);
                qs[i] = q[i] + k2q[i] * (h / 2.0);
            }
            accel(plant, data, cfg, qs, k3q, u, rhs, k3v);
            for i in 0..n {
                k4q[i] = v[i] + k3v[i] * h;
                qs[i] = q[i] + k3q[i] * h;
            }
            accel(plant, data, cfg, qs, k4q, u, rhs, k4v);
            for i in 0..n {
                q[i] += (v[i] + k2q[i] * 2.0 + k3q[i] * 2.0 + k4q[i]) * (h / 6.0);
                v[i] += (k1v[i] + k2v[i] * 2.0 + k3v[i] * 2.0 + k4v[i]) * (h / 6.0);
            }
        }
        check_finite("plant state q (diverged)", rk.q.as_slice())?;
        check_finite("plant state v (diverged)", rk.v.as_slice())?;
        self.q.copy_from(&rk.q);
        self.v.copy_from(&rk.v);
        self.applied.copy_from(&rk.u);
        self.t += self.cfg.control_dt;
        Ok(())
    }
}

impl<const N: usize> Simulator<N> {
    /// Set the true state (and reset the velocity estimator to it).
    pub fn set_state(&mut self, q: SVector<f64, N>, v: SVector<f64, N>) {
        self.q = q;
        self.v = v;
        let mut qm = q;
        self.quantise(&mut qm);
        self.q_meas_prev = qm;
        self.v_filt = v;
    }
}

/// The plant's acceleration for torque `u` at `(q, v)`, into `out`:
/// ABA on `u` minus the viscous and (if configured) smooth Coulomb friction.
#[allow(clippy::too_many_arguments)]
#[inline]
fn accel<D: Dof>(
    plant: &ModelOf<D>,
    data: &mut DataOf<D>,
    cfg: &SimConfig,
    q: &VecD<D>,
    v: &VecD<D>,
    u: &VecD<D>,
    rhs: &mut VecD<D>,
    out: &mut VecD<D>,
) where
    DefaultAllocator: DofAlloc<D>,
{
    for i in 0..plant.dof() {
        let mut f = plant.damping[i] * v[i];
        if cfg.coulomb {
            f += plant.coulomb[i] * friction::smooth_sign(v[i], cfg.coulomb_v_eps);
        }
        rhs[i] = u[i] - f;
    }
    out.copy_from(aba(plant, data, q, v, rhs));
}
