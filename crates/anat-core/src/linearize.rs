//! The sampled closed loop linearised around the desired trajectory: plant
//! (ABA with armature and friction, [`aba_derivatives`]), control law, and
//! sampling at the control period as the simulator does it ([`crate::sim`]):
//! the law's torque held (zero-order hold) over the plant's RK4 substeps, and
//! the velocity filter of the sensing preset as extra states.
//!
//! At a point `(q_d, q̇_d, q̈_d)` of the trajectory, with the plant exactly on
//! it and the measurement equal to it (so the law gives its feed-forward
//! torque `τ₀`), [`Linearizer::linearize`] computes
//!
//! - the **discrete-time transition Jacobian** `Φ = ∂z_{k+1}/∂z_k` of one
//!   control period, `z = (q, q̇)`, or `z = (q, q̇, q_prev, v_f)` when the
//!   velocity is estimated by the filtered difference of [`crate::sim`]
//!   (`q_prev` the last reading, `v_f` the filter's state), and its spectral
//!   radius: below 1, a small deviation from the trajectory shrinks over that
//!   period's frozen dynamics;
//! - the **continuous-time closed-loop poles**, the eigenvalues of
//!   `A = ∂(q̇, q̈)/∂(q, q̇)` with the law fed the true state continuously
//!   (no hold, no filter): the setting of the paper's analysis.
//!
//! The plant part of `Φ` is the exact derivative of the simulator's RK4 map
//! (the variational equations carried through every stage), so it agrees
//! with finite differences of [`crate::sim::Simulator::step`] to rounding.
//! The law's Jacobian `∂τ/∂(q, q̇)` is taken by **central differences of the
//! law itself** ([`LAW_FD_STEP`]), for all five laws alike: eq. (24)'s
//! per-joint mixing of measured and desired states has no compact analytic
//! derivative, and one code path for every law keeps them comparable.
//! Quantisation, saturation and torque noise are left out (they are not
//! differentiable, or not part of the dynamics); Coulomb friction is
//! linearised in its smooth form, as the plant applies it.
//!
//! Frozen-time analysis: a spectral radius below 1 at every point is the
//! standard local test of a slowly varying trajectory, not a proof for a
//! fast one (as the paper's analysis is local too).

use crate::control::{Controller, Gains, LawParams};
use crate::data::Data;
use crate::derivatives::{aba_derivatives, DerivativesData, Friction};
use crate::eigen::{eigenvalues, Spectrum, SquareMatrix};
use crate::error::{check_finite, Error, Result};
use crate::model::Model;
use crate::sim::{SimConfig, MAX_SUBSTEPS};
use nalgebra::{SMatrix, SVector};

/// Relative step of the law's central differences: `h = LAW_FD_STEP · (1 + |x|)`
/// (near the cube root of the machine epsilon, where truncation and rounding
/// errors of a central difference balance).
pub const LAW_FD_STEP: f64 = 1e-5;

type Mat<const N: usize> = SMatrix<f64, N, N>;

/// Sensitivities of `(q, q̇)` to `(q₀, q̇₀, τ)`, as three `N × N` blocks each.
#[derive(Clone, Copy, Debug)]
struct Sens<const N: usize> {
    q: [Mat<N>; 3],
    v: [Mat<N>; 3],
}

/// The plant's map over one control period, linearised: `δq' = Pqq δq + Pqv δq̇
/// + Pqu δτ`, `δq̇' = Pvq δq + Pvv δq̇ + Pvu δτ` (τ held over the period).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantFlow<const N: usize> {
    /// `∂q'/∂q`.
    pub pqq: Mat<N>,
    /// `∂q'/∂q̇`.
    pub pqv: Mat<N>,
    /// `∂q'/∂τ`.
    pub pqu: Mat<N>,
    /// `∂q̇'/∂q`.
    pub pvq: Mat<N>,
    /// `∂q̇'/∂q̇`.
    pub pvv: Mat<N>,
    /// `∂q̇'/∂τ`.
    pub pvu: Mat<N>,
}

/// What one [`Linearizer::linearize`] call found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Summary<const N: usize> {
    /// Spectral radius of the transition Jacobian (< 1: locally stable).
    pub spectral_radius: f64,
    /// The continuous pole of largest real part `(re, im)` \[1/s\]: the
    /// slowest (re > 0: unstable without sampling too).
    pub slowest: (f64, f64),
    /// The continuous pole of largest modulus `(re, im)` \[1/s\]: the fastest,
    /// the one a zero-order hold tolerates least.
    pub fastest: (f64, f64),
    /// The feed-forward torque `τ₀` the law gives on the trajectory.
    pub tau: SVector<f64, N>,
}

/// Linearises the sampled closed loop of one plant; holds every buffer, so
/// [`Linearizer::linearize`] allocates nothing.
#[derive(Clone, Debug)]
pub struct Linearizer<const N: usize> {
    plant: Model<N>,
    data: Data<N>,
    dd: DerivativesData<N>,
    friction: Friction,
    cfg: SimConfig,
    substeps: usize,
    h: f64,
    law_dq: Mat<N>,
    law_dv: Mat<N>,
    flow: PlantFlow<N>,
    transition: SquareMatrix,
    continuous: SquareMatrix,
    work: SquareMatrix,
    discrete: Spectrum,
    poles: Spectrum,
}

/// Plant substeps and their length for a control period: the simulator's
/// when `control_dt` is a whole multiple of `plant_dt`, else the fewest steps
/// no longer than `plant_dt` (so periods between multiples can be searched).
fn substeps_for(control_dt: f64, plant_dt: f64) -> Result<(usize, f64)> {
    for (what, v) in [("control_dt", control_dt), ("plant_dt", plant_dt)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::OutOfRange {
                what,
                value: v,
                expected: "finite and > 0",
            });
        }
    }
    let ratio = control_dt / plant_dt;
    let m = libm::ceil(ratio - 1e-9 * ratio).max(1.0);
    if m > MAX_SUBSTEPS as f64 {
        return Err(Error::OutOfRange {
            what: "control_dt / plant_dt",
            value: ratio,
            expected: "at most 10000 plant steps per control period",
        });
    }
    Ok((m as usize, control_dt / m))
}

impl<const N: usize> Linearizer<N> {
    /// For the simulator that [`crate::sim::Simulator::new`] builds from
    /// `model` and `cfg`: the plant is `model` with `cfg.mismatch` applied.
    pub fn new(model: &Model<N>, cfg: SimConfig) -> Result<Self> {
        let plant = model.with_scaled_inertia(&SVector::repeat(cfg.mismatch))?;
        Self::with_plant(plant, cfg)
    }

    /// With an explicit plant model (as [`crate::sim::Simulator::with_plant`];
    /// `cfg.mismatch` is not applied again).
    pub fn with_plant(plant: Model<N>, cfg: SimConfig) -> Result<Self> {
        let (substeps, h) = substeps_for(cfg.control_dt, cfg.plant_dt)?;
        if let Some(fc) = cfg.velocity_cutoff_hz {
            if !(fc.is_finite() && fc > 0.0) {
                return Err(Error::OutOfRange {
                    what: "velocity_cutoff_hz",
                    value: fc,
                    expected: "finite and > 0",
                });
            }
        }
        let n = if cfg.velocity_cutoff_hz.is_some() {
            4 * N
        } else {
            2 * N
        };
        let z = Mat::<N>::zeros();
        Ok(Self {
            data: Data::new(&plant),
            dd: DerivativesData::new(&plant),
            friction: Friction::of_sim(&cfg),
            plant,
            cfg,
            substeps,
            h,
            law_dq: z,
            law_dv: z,
            flow: PlantFlow {
                pqq: z,
                pqv: z,
                pqu: z,
                pvq: z,
                pvv: z,
                pvu: z,
            },
            transition: SquareMatrix::zeros(n)?,
            continuous: SquareMatrix::zeros(2 * N)?,
            work: SquareMatrix::zeros(n)?,
            discrete: Spectrum::default(),
            poles: Spectrum::default(),
        })
    }

    /// Change the control period (the filter's gain and the substeps follow).
    pub fn set_control_dt(&mut self, control_dt: f64) -> Result<()> {
        let (substeps, h) = substeps_for(control_dt, self.cfg.plant_dt)?;
        self.cfg.control_dt = control_dt;
        self.substeps = substeps;
        self.h = h;
        Ok(())
    }

    /// The control period \[s\].
    pub fn control_dt(&self) -> f64 {
        self.cfg.control_dt
    }

    /// The plant model.
    pub fn plant(&self) -> &Model<N> {
        &self.plant
    }

    /// Size of the discrete state: `2N`, or `4N` with the velocity filter.
    pub fn state_dim(&self) -> usize {
        self.transition.dim()
    }

    /// Linearise at the trajectory point `(q_d, v_d, a_d)` with the law
    /// `ctrl` (which must be stateless between calls, as every law of the
    /// registry is). Fills [`Linearizer::transition`], the spectra and
    /// the Jacobians. No allocation.
    ///
    /// # Errors
    /// Non-finite inputs, a law error, a singular mass matrix, or an
    /// eigenvalue iteration that does not converge.
    pub fn linearize<C: Controller<N> + ?Sized>(
        &mut self,
        ctrl: &mut C,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<Summary<N>> {
        check_finite("q_d", q_d.as_slice())?;
        check_finite("v_d", v_d.as_slice())?;
        check_finite("a_d", a_d.as_slice())?;
        let tau = ctrl.update(q_d, v_d, q_d, v_d, a_d)?.tau;
        self.law_jacobian_fd(ctrl, q_d, v_d, a_d)?;
        let (aq, av, minv) = self.plant_flow(q_d, v_d, &tau)?;

        // Continuous time: the law on the true state, no hold.
        let n2 = 2 * N;
        let c = &mut self.continuous;
        c.reset(n2)?;
        let acl_q = aq + minv * self.law_dq;
        let acl_v = av + minv * self.law_dv;
        for i in 0..N {
            c.set(i, N + i, 1.0);
            for j in 0..N {
                c.set(N + i, j, acl_q[(i, j)]);
                c.set(N + i, N + j, acl_v[(i, j)]);
            }
        }
        self.assemble_transition()?;

        self.work.copy_from(&self.continuous);
        eigenvalues(&mut self.work, &mut self.poles)?;
        self.work.copy_from(&self.transition);
        eigenvalues(&mut self.work, &mut self.discrete)?;
        Ok(Summary {
            spectral_radius: self.discrete.spectral_radius(),
            slowest: self.poles.rightmost(),
            fastest: self.poles.largest(),
            tau,
        })
    }

    /// The transition Jacobian of the last [`Linearizer::linearize`], state
    /// order `(q, q̇)` or `(q, q̇, q_prev, v_f)`.
    pub fn transition(&self) -> &SquareMatrix {
        &self.transition
    }

    /// The continuous closed-loop Jacobian `∂(q̇, q̈)/∂(q, q̇)` of the last call.
    pub fn continuous(&self) -> &SquareMatrix {
        &self.continuous
    }

    /// Eigenvalues of [`Linearizer::transition`].
    pub fn discrete_spectrum(&self) -> &Spectrum {
        &self.discrete
    }

    /// Eigenvalues of [`Linearizer::continuous`]: the continuous poles \[1/s\].
    pub fn poles(&self) -> &Spectrum {
        &self.poles
    }

    /// The law's Jacobian `(∂τ/∂q_meas, ∂τ/∂q̇_meas)` of the last call.
    pub fn law_jacobian(&self) -> (&Mat<N>, &Mat<N>) {
        (&self.law_dq, &self.law_dv)
    }

    /// The plant's linearised map over one control period, of the last call.
    pub fn plant_flow_jacobian(&self) -> &PlantFlow<N> {
        &self.flow
    }

    fn law_jacobian_fd<C: Controller<N> + ?Sized>(
        &mut self,
        ctrl: &mut C,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<()> {
        for j in 0..N {
            let hq = LAW_FD_STEP * (1.0 + q_d[j].abs());
            let (mut qp, mut qm) = (*q_d, *q_d);
            qp[j] += hq;
            qm[j] -= hq;
            let tp = ctrl.update(&qp, v_d, q_d, v_d, a_d)?.tau;
            let tm = ctrl.update(&qm, v_d, q_d, v_d, a_d)?.tau;
            self.law_dq.set_column(j, &((tp - tm) / (qp[j] - qm[j])));
            let hv = LAW_FD_STEP * (1.0 + v_d[j].abs());
            let (mut vp, mut vm) = (*v_d, *v_d);
            vp[j] += hv;
            vm[j] -= hv;
            let tp = ctrl.update(q_d, &vp, q_d, v_d, a_d)?.tau;
            let tm = ctrl.update(q_d, &vm, q_d, v_d, a_d)?.tau;
            self.law_dv.set_column(j, &((tp - tm) / (vp[j] - vm[j])));
        }
        Ok(())
    }

    /// One RK4 stage: the acceleration at `(q, v)` and the derivative of
    /// `q̈` along the stage's sensitivities `(sq, sv)` (and `τ` directly).
    #[allow(clippy::type_complexity)]
    fn stage(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        u: &SVector<f64, N>,
        s: &Sens<N>,
    ) -> Result<(SVector<f64, N>, [Mat<N>; 3])> {
        aba_derivatives(
            &self.plant,
            &mut self.data,
            &mut self.dd,
            q,
            v,
            u,
            self.friction,
        )?;
        let (aq, av, mi) = (&self.dd.ddq_dq, &self.dd.ddq_dv, &self.dd.minv);
        let dk = [
            aq * s.q[0] + av * s.v[0],
            aq * s.q[1] + av * s.v[1],
            aq * s.q[2] + av * s.v[2] + mi,
        ];
        Ok((self.dd.ddq, dk))
    }

    /// The plant's RK4 map over one control period from `(q0, v0)` with `u`
    /// held, and its exact derivative (variational equations through every
    /// stage, evaluated where [`crate::sim::Simulator::step`] evaluates).
    /// Returns `∂q̈/∂q`, `∂q̈/∂q̇`, `M⁻¹` at the start, for the continuous poles.
    fn plant_flow(
        &mut self,
        q0: &SVector<f64, N>,
        v0: &SVector<f64, N>,
        u: &SVector<f64, N>,
    ) -> Result<(Mat<N>, Mat<N>, Mat<N>)> {
        let h = self.h;
        let id = Mat::<N>::identity();
        let z = Mat::<N>::zeros();
        let mut s = Sens {
            q: [id, z, z],
            v: [z, id, z],
        };
        let (mut q, mut v) = (*q0, *v0);
        let mut start = None;
        // Stage sensitivities: position part is the previous stage's velocity part.
        let shift = |s: &Sens<N>, dq: &[Mat<N>; 3], dv: &[Mat<N>; 3], c: f64| Sens {
            q: core::array::from_fn(|j| s.q[j] + dq[j] * c),
            v: core::array::from_fn(|j| s.v[j] + dv[j] * c),
        };
        for _ in 0..self.substeps {
            let (k1v, dk1v) = self.stage(&q, &v, u, &s)?;
            if start.is_none() {
                start = Some((self.dd.ddq_dq, self.dd.ddq_dv, self.dd.minv));
            }
            let k1q = v;
            let dk1q = s.v;
            let k2q = v + k1v * (h / 2.0);
            let s2 = shift(&s, &dk1q, &dk1v, h / 2.0);
            let (k2v, dk2v) = self.stage(&(q + k1q * (h / 2.0)), &k2q, u, &s2)?;
            let dk2q = s2.v;
            let k3q = v + k2v * (h / 2.0);
            let s3 = shift(&s, &dk2q, &dk2v, h / 2.0);
            let (k3v, dk3v) = self.stage(&(q + k2q * (h / 2.0)), &k3q, u, &s3)?;
            let dk3q = s3.v;
            let k4q = v + k3v * h;
            let s4 = shift(&s, &dk3q, &dk3v, h);
            let (k4v, dk4v) = self.stage(&(q + k3q * h), &k4q, u, &s4)?;
            let dk4q = s4.v;
            q += (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (h / 6.0);
            v += (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (h / 6.0);
            for j in 0..3 {
                s.q[j] += (dk1q[j] + dk2q[j] * 2.0 + dk3q[j] * 2.0 + dk4q[j]) * (h / 6.0);
                s.v[j] += (dk1v[j] + dk2v[j] * 2.0 + dk3v[j] * 2.0 + dk4v[j]) * (h / 6.0);
            }
        }
        check_finite("plant state (diverged)", q.as_slice())?;
        check_finite("plant state (diverged)", v.as_slice())?;
        self.flow = PlantFlow {
            pqq: s.q[0],
            pqv: s.q[1],
            pqu: s.q[2],
            pvq: s.v[0],
            pvv: s.v[1],
            pvu: s.v[2],
        };
        // substeps ≥ 1, so the first stage always ran.
        start.ok_or(Error::OutOfRange {
            what: "plant substeps",
            value: 0.0,
            expected: ">= 1",
        })
    }

    /// `Φ` from the plant's flow and the law's Jacobian: with the filter,
    /// `v_f' = (1 − α) v_f + (α/dt)(q − q_prev)`, `q_prev' = q`, `τ = law(q, v_f')`.
    fn assemble_transition(&mut self) -> Result<()> {
        let f = &self.flow;
        let (kq, kv) = (&self.law_dq, &self.law_dv);
        let t = &mut self.transition;
        let put = |t: &mut SquareMatrix, bi: usize, bj: usize, m: &Mat<N>| {
            for i in 0..N {
                for j in 0..N {
                    t.set(bi * N + i, bj * N + j, m[(i, j)]);
                }
            }
        };
        match self.cfg.velocity_cutoff_hz {
            None => {
                t.reset(2 * N)?;
                put(t, 0, 0, &(f.pqq + f.pqu * kq));
                put(t, 0, 1, &(f.pqv + f.pqu * kv));
                put(t, 1, 0, &(f.pvq + f.pvu * kq));
                put(t, 1, 1, &(f.pvv + f.pvu * kv));
            }
            Some(fc) => {
                let dt = self.cfg.control_dt;
                let alpha = dt / (dt + 1.0 / (core::f64::consts::TAU * fc));
                let c = alpha / dt;
                let tq = kq + kv * c;
                let tp = kv * (-c);
                let tf = kv * (1.0 - alpha);
                t.reset(4 * N)?;
                put(t, 0, 0, &(f.pqq + f.pqu * tq));
                put(t, 0, 1, &f.pqv);
                put(t, 0, 2, &(f.pqu * tp));
                put(t, 0, 3, &(f.pqu * tf));
                put(t, 1, 0, &(f.pvq + f.pvu * tq));
                put(t, 1, 1, &f.pvv);
                put(t, 1, 2, &(f.pvu * tp));
                put(t, 1, 3, &(f.pvu * tf));
                for i in 0..N {
                    t.set(2 * N + i, i, 1.0);
                    t.set(3 * N + i, i, c);
                    t.set(3 * N + i, 2 * N + i, -c);
                    t.set(3 * N + i, 3 * N + i, 1.0 - alpha);
                }
            }
        }
        Ok(())
    }
}

/// `params` with every feedback gain scaled by `s`: Kp and Kd of the
/// hierarchical, PD and Slotine-Li laws, and the computed-torque gains
/// (γ = Kp/Kd, the sliding surfaces, stay; the robust term is unchanged).
pub fn scale_gains<const N: usize>(params: &LawParams<N>, s: f64) -> Result<LawParams<N>> {
    if !(s.is_finite() && s > 0.0) {
        return Err(Error::OutOfRange {
            what: "gain scaling",
            value: s,
            expected: "finite and > 0",
        });
    }
    let mut p = *params;
    p.gains = Gains::new(params.gains.kp * s, params.gains.kd * s)?;
    p.computed_torque = Gains::new(params.computed_torque.kp * s, params.computed_torque.kd * s)?;
    Ok(p)
}

/// Where [`largest_stable`] found the stability limit of a parameter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum StableLimit {
    /// Stable at every value tried, up to the search's maximum.
    AtLeast(f64),
    /// Stable at `stable`, unstable at `unstable` (within the tolerance).
    Between {
        /// Largest value found stable.
        stable: f64,
        /// Smallest value above it found unstable.
        unstable: f64,
    },
    /// Unstable at every value tried, down to the search's minimum.
    Below(f64),
}

impl StableLimit {
    /// The largest value known stable, if any.
    pub fn stable(&self) -> Option<f64> {
        match *self {
            StableLimit::AtLeast(x) => Some(x),
            StableLimit::Between { stable, .. } => Some(stable),
            StableLimit::Below(_) => None,
        }
    }
}

/// The largest `x` in `[min, max]` with `is_stable(x)`, from `start`: doubling
/// (or halving) until the verdict changes, then bisecting geometrically until
/// `unstable / stable − 1 ≤ rel_tol`. Assumes one stable interval below the
/// limit (the usual shape for a control period or a gain scale).
pub fn largest_stable(
    start: f64,
    min: f64,
    max: f64,
    rel_tol: f64,
    mut is_stable: impl FnMut(f64) -> Result<bool>,
) -> Result<StableLimit> {
    let ok = |v: f64| v.is_finite() && v > 0.0;
    if !(ok(start) && ok(min) && ok(max) && min <= start && start <= max && ok(rel_tol)) {
        return Err(Error::OutOfRange {
            what: "stability search range",
            value: start,
            expected: "0 < min <= start <= max, rel_tol > 0",
        });
    }
    let (mut lo, mut hi);
    if is_stable(start)? {
        lo = start;
        loop {
            if lo >= max {
                return Ok(StableLimit::AtLeast(max));
            }
            let x = (lo * 2.0).min(max);
            if is_stable(x)? {
                lo = x;
            } else {
                hi = x;
                break;
            }
        }
    } else {
        hi = start;
        loop {
            if hi <= min {
                return Ok(StableLimit::Below(min));
            }
            let x = (hi / 2.0).max(min);
            if is_stable(x)? {
                lo = x;
                break;
            }
            hi = x;
        }
    }
    while hi / lo - 1.0 > rel_tol {
        let mid = libm::sqrt(lo * hi);
        if is_stable(mid)? {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Ok(StableLimit::Between {
        stable: lo,
        unstable: hi,
    })
}
