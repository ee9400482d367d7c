//! Excitation: finite Fourier-series joint trajectories (Swevers et al.),
//! starting and ending at rest, inside the joint limits, optimised for the
//! condition number of the stacked base regressor.

use crate::base::{push_rows, BaseParams};
use crate::error::{IdentError, Result};
use anat_core::regressor::param_count;
use anat_core::rng::SplitMix64;
use anat_core::{friction, regressor, rnea, Data, Model, Regressor};
use nalgebra::{DMatrix, SVector};
use std::f64::consts::TAU;

/// A periodic joint trajectory
/// `q_j(t) = q0_j + Σ_l a_jl/(ω l) sin(ω l t) − b_jl/(ω l) cos(ω l t)`,
/// `ω = 2π / period`, with `Σ_l a_jl = 0` and `Σ_l l b_jl = 0` so that it is at
/// rest (q̇ = q̈ = 0) at t = 0 and after every whole period.
#[derive(Clone, Debug, PartialEq)]
pub struct Fourier {
    /// Period \[s\].
    pub period: f64,
    /// Offsets `q0` per joint \[rad or m\].
    pub offset: Vec<f64>,
    /// Sine coefficients `a` (joints × harmonics) \[rad/s or m/s\].
    pub a: DMatrix<f64>,
    /// Cosine coefficients `b` (joints × harmonics) \[rad/s or m/s\].
    pub b: DMatrix<f64>,
}

impl Fourier {
    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.offset.len()
    }

    /// Number of harmonics.
    pub fn harmonics(&self) -> usize {
        self.a.ncols()
    }

    /// Position, velocity and acceleration of joint `j` at time `t`.
    pub fn joint(&self, j: usize, t: f64) -> [f64; 3] {
        let w = TAU / self.period;
        let (mut q, mut v, mut acc) = (self.offset[j], 0.0, 0.0);
        for l in 0..self.harmonics() {
            let wl = w * (l + 1) as f64;
            let (s, c) = (wl * t).sin_cos();
            let (a, b) = (self.a[(j, l)], self.b[(j, l)]);
            q += a / wl * s - b / wl * c;
            v += a * c + b * s;
            acc += -a * wl * s + b * wl * c;
        }
        [q, v, acc]
    }

    /// `(q, q̇, q̈)` at time `t`.
    pub fn sample<const N: usize>(&self, t: f64) -> [SVector<f64, N>; 3] {
        let mut out = [SVector::zeros(); 3];
        for j in 0..N.min(self.dof()) {
            let s = self.joint(j, t);
            for k in 0..3 {
                out[k][j] = s[k];
            }
        }
        out
    }

    /// Enforce rest at t = 0: remove the part of `a` with non-zero sum and the
    /// part of `b` with non-zero `Σ l b_l` (orthogonal projections).
    fn project_rest(&mut self) {
        let h = self.harmonics();
        let l2: f64 = (1..=h).map(|l| (l * l) as f64).sum();
        for j in 0..self.dof() {
            let sa: f64 = (0..h).map(|l| self.a[(j, l)]).sum::<f64>() / h as f64;
            let sb: f64 = (0..h).map(|l| (l + 1) as f64 * self.b[(j, l)]).sum::<f64>() / l2;
            for l in 0..h {
                self.a[(j, l)] -= sa;
                self.b[(j, l)] -= sb * (l + 1) as f64;
            }
        }
    }
}

/// Settings of [`optimise_excitation`].
#[derive(Clone, Debug, PartialEq)]
pub struct ExcitationConfig {
    /// Period \[s\].
    pub period: f64,
    /// Harmonics per joint.
    pub harmonics: usize,
    /// Centre of the motion per joint; `None`: the middle of the position
    /// limits (0 where unlimited).
    pub center: Option<Vec<f64>>,
    /// Acceleration limit per joint \[rad/s² or m/s²\] (URDF has none).
    pub accel_limit: Vec<f64>,
    /// Fraction of every limit (position range about the centre, velocity,
    /// acceleration, effort) the trajectory may use, for margin between the
    /// check's samples and for the tracking error.
    pub margin: f64,
    /// Samples per period for the limit check and the condition number.
    pub samples: usize,
    /// Random starts.
    pub starts: usize,
    /// Local refinement steps after the best start.
    pub iterations: usize,
    /// Coulomb width of the regressor \[rad/s or m/s\].
    pub v_eps: f64,
    /// Seed.
    pub seed: u64,
}

impl ExcitationConfig {
    /// Defaults for an `n`-joint robot: 10 s period, 5 harmonics, 5 rad/s² (or
    /// m/s²) acceleration limits, 80 % of the limits.
    pub fn new(n: usize) -> Self {
        Self {
            period: 10.0,
            harmonics: 5,
            center: None,
            accel_limit: vec![5.0; n],
            margin: 0.8,
            samples: 100,
            starts: 12,
            iterations: 150,
            v_eps: 1e-3,
            seed: 11,
        }
    }
}

/// An optimised excitation and its quality.
#[derive(Clone, Debug, PartialEq)]
pub struct Excitation {
    /// The trajectory.
    pub trajectory: Fourier,
    /// Condition number of the column-normalised base regressor stacked over
    /// one period.
    pub condition: f64,
    /// Largest |q̈| / acceleration limit, |q̇| / velocity limit, |τ| / effort,
    /// position use of the range (each ≤ margin).
    pub peak_ratio: [f64; 4],
}

/// Find a Fourier excitation of `model` within its limits that minimises the
/// condition number of the stacked base regressor (random starts, then a
/// random local search with a shrinking step). Torque is checked with the
/// model's inverse dynamics plus viscous and Coulomb friction.
pub fn optimise_excitation<const N: usize>(
    model: &Model<N>,
    base: &BaseParams,
    cfg: &ExcitationConfig,
) -> Result<Excitation> {
    validate_cfg::<N>(cfg)?;
    let center: Vec<f64> = match &cfg.center {
        Some(c) => c.clone(),
        None => model
            .limits()
            .iter()
            .map(|l| {
                if l.lower.is_finite() && l.upper.is_finite() {
                    0.5 * (l.lower + l.upper)
                } else {
                    0.0
                }
            })
            .collect(),
    };
    let mut rng = SplitMix64::new(cfg.seed);
    let mut ev = Evaluator::new(model, base, cfg, center.clone());
    let mut best: Option<(Fourier, f64, [f64; 4])> = None;
    let mut last_reason = String::from("no candidate evaluated");
    let random = |rng: &mut SplitMix64| DMatrix::from_fn(N, cfg.harmonics, |_, _| rng.normal());
    for _ in 0..cfg.starts {
        let f = Fourier {
            period: cfg.period,
            offset: center.clone(),
            a: random(&mut rng),
            b: random(&mut rng),
        };
        match ev.evaluate(f) {
            Ok((f, c, r)) => {
                if best.as_ref().is_none_or(|b| c < b.1) {
                    best = Some((f, c, r));
                }
            }
            Err(e) => last_reason = e,
        }
    }
    let Some(mut best) = best else {
        return Err(IdentError::NoExcitation {
            reason: last_reason,
        });
    };
    let mut step = 0.3;
    for _ in 0..cfg.iterations {
        let scale = best.0.a.abs().max().max(best.0.b.abs().max()).max(1e-9);
        let mut f = best.0.clone();
        f.a += random(&mut rng) * (step * scale);
        f.b += random(&mut rng) * (step * scale);
        match ev.evaluate(f) {
            Ok((f, c, r)) if c < best.1 => best = (f, c, r),
            _ => step = (step * 0.97).max(0.02),
        }
    }
    Ok(Excitation {
        trajectory: best.0,
        condition: best.1,
        peak_ratio: best.2,
    })
}

fn validate_cfg<const N: usize>(cfg: &ExcitationConfig) -> Result<()> {
    let bad = |what, value: f64, expected| {
        Err(IdentError::Config {
            what,
            value,
            expected,
        })
    };
    if !(cfg.period.is_finite() && cfg.period > 0.0) {
        return bad("period", cfg.period, "finite and > 0 s");
    }
    if cfg.harmonics < 2 {
        return bad(
            "harmonics",
            cfg.harmonics as f64,
            ">= 2 (rest at both ends takes two constraints per joint)",
        );
    }
    if !(cfg.margin > 0.0 && cfg.margin <= 1.0) {
        return bad("margin", cfg.margin, "in (0, 1]");
    }
    if cfg.accel_limit.len() != N {
        return Err(IdentError::Shape {
            what: "accel_limit",
            got: cfg.accel_limit.len(),
            expected: N,
            unit: "entries",
        });
    }
    if let Some(a) = cfg
        .accel_limit
        .iter()
        .find(|a| !(a.is_finite() && **a > 0.0))
    {
        return bad("accel_limit", *a, "finite and > 0");
    }
    if let Some(c) = &cfg.center {
        if c.len() != N {
            return Err(IdentError::Shape {
                what: "center",
                got: c.len(),
                expected: N,
                unit: "entries",
            });
        }
    }
    if cfg.samples < 10 || cfg.starts == 0 {
        return bad(
            "samples / starts",
            cfg.samples as f64,
            "samples >= 10, starts >= 1",
        );
    }
    Ok(())
}

/// Scales candidates into the limits and scores them.
struct Evaluator<'a, const N: usize> {
    model: &'a Model<N>,
    base: &'a BaseParams,
    cfg: &'a ExcitationConfig,
    center: Vec<f64>,
    data: Data<N>,
    reg: Regressor<N>,
    w: DMatrix<f64>,
}

impl<'a, const N: usize> Evaluator<'a, N> {
    fn new(
        model: &'a Model<N>,
        base: &'a BaseParams,
        cfg: &'a ExcitationConfig,
        center: Vec<f64>,
    ) -> Self {
        Self {
            model,
            base,
            cfg,
            center,
            data: Data::new(model),
            reg: Regressor::new(),
            w: DMatrix::zeros(cfg.samples * N, param_count(N)),
        }
    }

    fn times(&self) -> impl Iterator<Item = f64> + '_ {
        let n = self.cfg.samples;
        (0..n).map(move |k| self.cfg.period * k as f64 / n as f64)
    }

    /// Project onto rest, scale each joint into its kinematic limits, shrink
    /// until the torques fit, and return the condition number.
    fn evaluate(
        &mut self,
        mut f: Fourier,
    ) -> std::result::Result<(Fourier, f64, [f64; 4]), String> {
        f.project_rest();
        let m = self.cfg.margin;
        for j in 0..N {
            f.offset[j] = 0.0;
            let (mut dmax, mut dmin, mut vmax, mut amax) = (f64::MIN, f64::MAX, 0.0f64, 0.0f64);
            for t in self.times() {
                let [q, v, a] = f.joint(j, t);
                dmax = dmax.max(q);
                dmin = dmin.min(q);
                vmax = vmax.max(v.abs());
                amax = amax.max(a.abs());
            }
            let l = &self.model.limits()[j];
            let c = self.center[j];
            // Centre the swing on `c`; then fit it into the range.
            let mid = 0.5 * (dmax + dmin);
            let half = 0.5 * (dmax - dmin);
            let room = (l.upper - c).min(c - l.lower);
            let mut s = f64::INFINITY;
            if room.is_finite() {
                s = s.min(m * room / half.max(1e-300));
            }
            if l.velocity.is_finite() {
                s = s.min(m * l.velocity / vmax.max(1e-300));
            }
            s = s.min(m * self.cfg.accel_limit[j] / amax.max(1e-300));
            if !s.is_finite() || s <= 0.0 {
                return Err(format!(
                    "joint {}: no finite scale fits the limits (range {room}, velocity {})",
                    j + 1,
                    l.velocity
                ));
            }
            for l in 0..f.harmonics() {
                f.a[(j, l)] *= s;
                f.b[(j, l)] *= s;
            }
            f.offset[j] = c - s * mid;
        }
        let mut ratio = self.torque_ratio(&f);
        for _ in 0..30 {
            if ratio.0 <= m {
                break;
            }
            // Torque grows at most quadratically with the scale.
            let shrink = (m / ratio.0).sqrt().min(0.95);
            let c = self.center.clone();
            for j in 0..N {
                let mid_old = f.offset[j];
                for l in 0..f.harmonics() {
                    f.a[(j, l)] *= shrink;
                    f.b[(j, l)] *= shrink;
                }
                f.offset[j] = c[j] + (mid_old - c[j]) * shrink;
            }
            ratio = self.torque_ratio(&f);
        }
        if ratio.0 > m {
            return Err(format!(
                "joint {}: torque {:.4} above {:.0} % of the effort limit",
                ratio.1 + 1,
                ratio.2,
                m * 100.0
            ));
        }
        let cond = self.condition(&f);
        let peaks = self.peaks(&f, ratio.0);
        Ok((f, cond, peaks))
    }

    /// (largest |τ| / effort, its joint, its torque).
    fn torque_ratio(&mut self, f: &Fourier) -> (f64, usize, f64) {
        let mut worst = (0.0, 0, 0.0);
        let times: Vec<f64> = self.times().collect();
        for t in times {
            let [q, v, a] = f.sample::<N>(t);
            let tau = *rnea(self.model, &mut self.data, &q, &v, &a)
                + friction::total(self.model, &v, self.cfg.v_eps);
            for j in 0..N {
                let r = tau[j].abs() / self.model.limits()[j].effort;
                if r > worst.0 {
                    worst = (r, j, tau[j]);
                }
            }
        }
        worst
    }

    fn peaks(&self, f: &Fourier, torque: f64) -> [f64; 4] {
        let mut p = [0.0, 0.0, torque, 0.0];
        for j in 0..N {
            let l = &self.model.limits()[j];
            for t in self.times() {
                let [q, v, a] = f.joint(j, t);
                p[0] = p[0].max(a.abs() / self.cfg.accel_limit[j]);
                p[1] = p[1].max(v.abs() / l.velocity);
                let room = (l.upper - self.center[j]).min(self.center[j] - l.lower);
                p[3] = p[3].max((q - self.center[j]).abs() / room);
            }
        }
        p
    }

    fn condition(&mut self, f: &Fourier) -> f64 {
        let times: Vec<f64> = self.times().collect();
        for (k, t) in times.into_iter().enumerate() {
            let [q, v, a] = f.sample::<N>(t);
            regressor(
                self.model,
                &mut self.data,
                &mut self.reg,
                &q,
                &v,
                &a,
                self.cfg.v_eps,
            );
            push_rows(&self.reg, &mut self.w, k * N);
        }
        let wb = self.base.base_columns(&self.w);
        crate::estimate::scaled_condition(&wb).0
    }
}
