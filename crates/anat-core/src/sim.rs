//! The simulated plant: ABA forward dynamics with viscous and Coulomb friction,
//! RK4 at the plant rate, torque held (zero-order hold) over each control
//! period, quantised encoders, filtered-difference velocity, torque saturation,
//! model mismatch and seeded noise.

use crate::aba::aba;
use crate::data::Data;
use crate::error::{check_finite, Error, Result};
use crate::friction;
use crate::model::Model;
use crate::rng::SplitMix64;
use nalgebra::SVector;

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

/// What the controller sees.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement<const N: usize> {
    /// Measured (quantised) positions.
    pub q: SVector<f64, N>,
    /// Estimated velocities.
    pub v: SVector<f64, N>,
}

/// The simulated robot.
#[derive(Clone, Debug)]
pub struct Simulator<const N: usize> {
    plant: Model<N>,
    data: Data<N>,
    cfg: SimConfig,
    substeps: usize,
    rng: SplitMix64,
    q: SVector<f64, N>,
    v: SVector<f64, N>,
    t: f64,
    q_meas_prev: SVector<f64, N>,
    v_filt: SVector<f64, N>,
    applied: SVector<f64, N>,
}

impl<const N: usize> Simulator<N> {
    /// A plant built from `model` with the config's mismatch, at rest at `q0`.
    pub fn new(model: &Model<N>, cfg: SimConfig, q0: SVector<f64, N>) -> Result<Self> {
        let plant = model.with_scaled_inertia(&SVector::repeat(cfg.mismatch))?;
        Self::with_plant(plant, cfg, q0)
    }

    /// With an explicit plant model (e.g. one with a payload).
    pub fn with_plant(plant: Model<N>, cfg: SimConfig, q0: SVector<f64, N>) -> Result<Self> {
        let substeps = cfg.validate()?;
        check_finite("q0", q0.as_slice())?;
        let mut s = Self {
            data: Data::new(&plant),
            plant,
            cfg,
            substeps,
            rng: SplitMix64::new(cfg.seed),
            q: q0,
            v: SVector::zeros(),
            t: 0.0,
            q_meas_prev: SVector::zeros(),
            v_filt: SVector::zeros(),
            applied: SVector::zeros(),
        };
        s.q_meas_prev = s.quantise(&q0);
        Ok(s)
    }

    /// Set the true state (and reset the velocity estimator to it).
    pub fn set_state(&mut self, q: SVector<f64, N>, v: SVector<f64, N>) {
        self.q = q;
        self.v = v;
        self.q_meas_prev = self.quantise(&q);
        self.v_filt = v;
    }

    /// Set the velocity estimator's state: the last position reading and the
    /// filter's output (what [`Simulator::set_state`] resets to `q`, `v`).
    pub fn set_estimator(&mut self, q_prev: SVector<f64, N>, v_filt: SVector<f64, N>) {
        self.q_meas_prev = q_prev;
        self.v_filt = v_filt;
    }

    /// True positions.
    pub fn q(&self) -> &SVector<f64, N> {
        &self.q
    }
    /// True velocities.
    pub fn v(&self) -> &SVector<f64, N> {
        &self.v
    }
    /// Simulated time \[s\].
    pub fn time(&self) -> f64 {
        self.t
    }
    /// The plant model.
    pub fn plant(&self) -> &Model<N> {
        &self.plant
    }
    /// The config.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }
    /// Torque applied during the last period (after saturation and noise).
    pub fn applied_torque(&self) -> &SVector<f64, N> {
        &self.applied
    }

    fn quantise(&self, q: &SVector<f64, N>) -> SVector<f64, N> {
        SVector::from_fn(|i, _| {
            let res = if self.plant.joints[i].is_revolute() {
                self.cfg.counts_per_rev.map(|c| core::f64::consts::TAU / c)
            } else {
                self.cfg.counts_per_m.map(|c| 1.0 / c)
            };
            match res {
                Some(r) => libm::floor(q[i] / r) * r,
                None => q[i],
            }
        })
    }

    /// Sensor reading at the current instant. Call once per control period:
    /// the velocity estimate differentiates successive readings.
    pub fn measure(&mut self) -> Measurement<N> {
        let qm = self.quantise(&self.q);
        let v = match self.cfg.velocity_cutoff_hz {
            None => self.v,
            Some(fc) => {
                let dt = self.cfg.control_dt;
                let raw = (qm - self.q_meas_prev) / dt;
                let alpha = dt / (dt + 1.0 / (core::f64::consts::TAU * fc));
                self.v_filt += (raw - self.v_filt) * alpha;
                self.v_filt
            }
        };
        self.q_meas_prev = qm;
        Measurement { q: qm, v }
    }

    fn accel(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        tau: &SVector<f64, N>,
    ) -> SVector<f64, N> {
        let mut f = friction::viscous(&self.plant, v);
        if self.cfg.coulomb {
            f += friction::coulomb_smooth(&self.plant, v, self.cfg.coulomb_v_eps);
        }
        *aba(&self.plant, &mut self.data, q, v, &(tau - f))
    }

    /// Apply `tau` for one control period (RK4 substeps). Returns an error,
    /// leaving the state unchanged, if `tau` is not finite or the plant diverges.
    pub fn step(&mut self, tau: &SVector<f64, N>) -> Result<()> {
        check_finite("tau", tau.as_slice())?;
        let mut u = *tau;
        if self.cfg.saturate {
            for i in 0..N {
                let lim = self.plant.limits[i].effort;
                u[i] = u[i].clamp(-lim, lim);
            }
        }
        if self.cfg.torque_noise > 0.0 {
            for i in 0..N {
                let scale = if self.plant.joints[i].is_revolute() {
                    1.0
                } else {
                    10.0
                };
                u[i] += self.rng.normal() * self.cfg.torque_noise * scale;
            }
        }
        let h = self.cfg.plant_dt;
        let (mut q, mut v) = (self.q, self.v);
        for _ in 0..self.substeps {
            let k1v = self.accel(&q, &v, &u);
            let k1q = v;
            let k2q = v + k1v * (h / 2.0);
            let k2v = self.accel(&(q + k1q * (h / 2.0)), &k2q, &u);
            let k3q = v + k2v * (h / 2.0);
            let k3v = self.accel(&(q + k2q * (h / 2.0)), &k3q, &u);
            let k4q = v + k3v * h;
            let k4v = self.accel(&(q + k3q * h), &k4q, &u);
            q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
            v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
        }
        check_finite("plant state q (diverged)", q.as_slice())?;
        check_finite("plant state v (diverged)", v.as_slice())?;
        self.q = q;
        self.v = v;
        self.applied = u;
        self.t += self.cfg.control_dt;
        Ok(())
    }
}
