//! Analytical derivatives of inverse and forward dynamics (Carpentier &
//! Mansard, "Analytical derivatives of rigid body dynamics algorithms",
//! RSS 2018; Pinocchio's `computeRNEADerivatives` / `computeABADerivatives`).
//!
//! Everything is done in the base frame. A change of `q_j` moves the whole
//! subtree of `j` rigidly with the twist `S_j δq_j`; a rigid motion leaves the
//! torques `τ_k = S_kᵀ F_k` of the joints it moves unchanged, so only the
//! "intrinsic" change of velocities and accelerations is left, and it is the
//! same for every body of the subtree (`dV_j`, `dA_j` below). The composite
//! quantities of each subtree then give a whole row and column of `∂τ/∂q`
//! and `∂τ/∂q̇` at once: one forward and two backward passes, O(N · depth)
//! like CRBA.
//!
//! Friction is not part of the rigid-body recursion (nor of Pinocchio's): the
//! simulator's plant applies `τ − F q̇ − F_c tanh(q̇ / v_eps)` to ABA, so its
//! inverse dynamics is `rnea(q, q̇, q̈) + F q̇ + F_c tanh(q̇ / v_eps)`, and
//! [`Friction`] picks how much of that the derivatives include. Armature is in
//! `M` (the diagonal of `∂τ/∂q̈`), as in [`crate::rnea()`] and [`crate::aba()`].
//!
//! The buffers live in [`DerivativesData`], apart from [`Data`]: they are
//! about 80 numbers per joint and six N×N matrices, which every control loop
//! holding a `Data` would otherwise carry and clone for nothing.

use crate::crba::{world_axis, OriginInertia};
use crate::data::Data;
use crate::error::{Error, Result};
use crate::friction;
use crate::model::{Model, BASE};
use crate::sim::SimConfig;
use crate::spatial::{Force, Motion};
use nalgebra::{SMatrix, SVector, Vector3};

/// Which joint friction the derivatives include, on top of the rigid-body
/// dynamics and the armature.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Friction {
    /// None: the rigid-body terms only, as Pinocchio computes them.
    None,
    /// Viscous `F q̇` ([`crate::friction::viscous`]).
    Viscous,
    /// Viscous and smooth Coulomb `F q̇ + F_c tanh(q̇ / v_eps)`
    /// ([`crate::friction::total`]).
    ViscousCoulomb {
        /// Velocity scale of the smooth Coulomb model \[rad/s or m/s\].
        v_eps: f64,
    },
}

impl Friction {
    /// The friction the simulator's plant applies under `cfg`.
    pub fn of_sim(cfg: &SimConfig) -> Self {
        if cfg.coulomb {
            Self::ViscousCoulomb {
                v_eps: cfg.coulomb_v_eps,
            }
        } else {
            Self::Viscous
        }
    }

    /// The friction torque at velocity `v` and its (diagonal) derivative.
    fn torque<const N: usize>(
        &self,
        model: &Model<N>,
        v: &SVector<f64, N>,
    ) -> (SVector<f64, N>, SVector<f64, N>) {
        match *self {
            Self::None => (SVector::zeros(), SVector::zeros()),
            Self::Viscous => (friction::viscous(model, v), model.damping),
            Self::ViscousCoulomb { v_eps } => {
                // Same clamp as `coulomb_smooth`, so value and slope agree.
                let eps = v_eps.max(f64::MIN_POSITIVE);
                let slope = SVector::from_fn(|i, _| {
                    let t = libm::tanh(v[i] / eps);
                    model.damping[i] + model.coulomb[i] * (1.0 - t * t) / eps
                });
                (friction::total(model, v, v_eps), slope)
            }
        }
    }
}

/// Buffers and results of [`rnea_derivatives`] and [`aba_derivatives`]
/// (Pinocchio's `dtau_dq`, `dtau_dv`, `M`, `ddq_dq`, `ddq_dv`, `Minv`).
/// All matrices are dense with both triangles filled; row = output joint,
/// column = input joint.
#[derive(Clone, Debug)]
pub struct DerivativesData<const N: usize> {
    /// Joint motion `S_i` in the base frame.
    s: [Motion; N],
    /// Body twists, base frame.
    ov: [Motion; N],
    /// Body accelerations with gravity (`a − g`), base frame.
    oa: [Motion; N],
    /// `dV_i = v_λ(i) × S_i`: intrinsic change of the subtree's twists per `q_i`.
    dv: [Motion; N],
    /// `dA_i = a_λ(i) × S_i + v_λ(i) × dV_i`: same for the accelerations.
    da: [Motion; N],
    /// Body inertias (base frame, about the base origin).
    yb: [OriginInertia; N],
    /// Composite inertias (base frame, about the base origin).
    yc: [OriginInertia; N],
    /// Composite momenta `Σ I_k v_k`.
    hc: [Force; N],
    /// Symmetric part of the composite `B = ∂f/∂v` term (see [`body_k`]).
    kc: [[f64; 6]; N],
    /// Composite wrenches `Σ (I_k a_k + v_k ×* I_k v_k)`.
    fc: [Force; N],
    /// Acceleration wrenches added after the first backward pass ([`aba_derivatives`]).
    fa: [Force; N],
    /// `Yc_i S_i`.
    ys: [Force; N],
    /// Angular part of `Bc_iᵀ S_i` (its linear part is zero).
    bts: [Vector3<f64>; N],
    /// `Yc_i dA_i + Bc_i dV_i + S_i ×* F_i`: the subtree's wrench change per `q_i`.
    dfdq: [Force; N],
    /// `Bc_i S_i + 2 Yc_i dV_i`: the subtree's wrench change per `q̇_i`.
    dfdv: [Force; N],
    /// Inverse dynamics `τ` at the last state (rigid body + armature + friction).
    pub tau: SVector<f64, N>,
    /// `∂τ/∂q`.
    pub dtau_dq: SMatrix<f64, N, N>,
    /// `∂τ/∂q̇` (friction included as chosen).
    pub dtau_dv: SMatrix<f64, N, N>,
    /// `∂τ/∂q̈ = M(q)`, armature included.
    pub mass_matrix: SMatrix<f64, N, N>,
    /// Forward dynamics `q̈` ([`aba_derivatives`]).
    pub ddq: SVector<f64, N>,
    /// `∂q̈/∂q = −M⁻¹ ∂τ/∂q` ([`aba_derivatives`]).
    pub ddq_dq: SMatrix<f64, N, N>,
    /// `∂q̈/∂q̇ = −M⁻¹ ∂τ/∂q̇` ([`aba_derivatives`]).
    pub ddq_dv: SMatrix<f64, N, N>,
    /// `∂q̈/∂τ = M⁻¹` ([`aba_derivatives`]).
    pub minv: SMatrix<f64, N, N>,
}

impl<const N: usize> DerivativesData<N> {
    /// Buffers for `model` (all zero).
    pub fn new(_model: &Model<N>) -> Self {
        Self {
            s: [Motion::ZERO; N],
            ov: [Motion::ZERO; N],
            oa: [Motion::ZERO; N],
            dv: [Motion::ZERO; N],
            da: [Motion::ZERO; N],
            yb: [OriginInertia::default(); N],
            yc: [OriginInertia::default(); N],
            hc: [Force::ZERO; N],
            kc: [[0.0; 6]; N],
            fc: [Force::ZERO; N],
            fa: [Force::ZERO; N],
            ys: [Force::ZERO; N],
            bts: [Vector3::zeros(); N],
            dfdq: [Force::ZERO; N],
            dfdv: [Force::ZERO; N],
            tau: SVector::zeros(),
            dtau_dq: SMatrix::zeros(),
            dtau_dv: SMatrix::zeros(),
            mass_matrix: SMatrix::zeros(),
            ddq: SVector::zeros(),
            ddq_dq: SMatrix::zeros(),
            ddq_dv: SMatrix::zeros(),
            minv: SMatrix::zeros(),
        }
    }
}

#[inline(always)]
fn arr(m: &Motion) -> [f64; 6] {
    [m.lin.x, m.lin.y, m.lin.z, m.ang.x, m.ang.y, m.ang.z]
}

#[inline(always)]
fn force(f: [f64; 6]) -> Force {
    Force::new(
        Vector3::new(f[0], f[1], f[2]),
        Vector3::new(f[3], f[4], f[5]),
    )
}

#[inline(always)]
fn mul(y: &OriginInertia, m: &Motion) -> Force {
    force(y.mul_motion(&arr(m)))
}

/// Symmetric part `K` of the body's `B = ∂f/∂v`-like operator
/// `B m = v ×* (I m) − I (v × m) + m ×* (I v)`. Worked out by blocks, `B` only
/// sees the angular part `m_ω`: `B m = (−2 h_lin × m_ω, K m_ω − h_ang × m_ω)`
/// with `h = I v` and `K = [ω]I_o − I_o[ω] − ([v][c] + [c][v])`, `c` the first
/// moment `m·com`, `I_o` the rotational inertia about the origin. `K` is
/// symmetric (unique entries xx, yy, zz, xy, xz, yz) and everything is
/// additive, so composites are sums.
#[inline(always)]
fn body_k(y: &OriginInertia, v: &Motion) -> [f64; 6] {
    y.rotational_rate(&arr(v))
}

/// `K x` for symmetric `K` given by its unique entries.
#[inline(always)]
fn sym_mul(k: &[f64; 6], x: &Vector3<f64>) -> Vector3<f64> {
    let [xx, yy, zz, xy, xz, yz] = *k;
    Vector3::new(
        xx * x.x + xy * x.y + xz * x.z,
        xy * x.x + yy * x.y + yz * x.z,
        xz * x.x + yz * x.y + zz * x.z,
    )
}

/// `Bc m` for a composite with momentum `h` and symmetric part `k`.
#[inline(always)]
fn b_mul(h: &Force, k: &[f64; 6], m: &Motion) -> Force {
    Force::new(
        h.lin.cross(&m.ang) * -2.0,
        sym_mul(k, &m.ang) - h.ang.cross(&m.ang),
    )
}

/// Derivatives of inverse dynamics at `(q, q̇, q̈)`: fills `dd.tau`,
/// `dd.dtau_dq`, `dd.dtau_dv` and `dd.mass_matrix` (`∂τ/∂q̈`), with the
/// armature and the chosen `friction`. With [`Friction::None`] these are
/// Pinocchio's `computeRNEADerivatives` (its `M` with both triangles).
/// Also fills the poses `data.li_m_i`, `data.o_m_i`.
///
/// ```
/// use anat_core::derivatives::{rnea_derivatives, DerivativesData, Friction};
/// use anat_core::{crba, Data, Model};
/// use nalgebra::SVector;
/// let model = Model::<5>::anat();
/// let (mut data, mut dd) = (Data::new(&model), DerivativesData::new(&model));
/// let q = SVector::from([0.1, 0.2, -0.3, 0.4, 0.02]);
/// rnea_derivatives(&model, &mut data, &mut dd, &q, &q, &q, Friction::Viscous);
/// let m = *crba(&model, &mut data, &q);
/// assert!((dd.mass_matrix - m).norm() < 1e-12);
/// ```
pub fn rnea_derivatives<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    dd: &mut DerivativesData<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    a: &SVector<f64, N>,
    friction: Friction,
) {
    if model.principal_inertias {
        forward::<N, true>(model, data, dd, q, v, a);
    } else {
        forward::<N, false>(model, data, dd, q, v, a);
    }
    composites(model, dd);
    q_columns::<N, false>(model, dd);
    dd.tau += model.armature.component_mul(a);
    add_armature_friction(model, dd, v, friction);
}

/// Armature on the diagonal of `M`, friction in `τ` and on the diagonal of
/// `∂τ/∂q̇`.
#[inline(always)]
fn add_armature_friction<const N: usize>(
    model: &Model<N>,
    dd: &mut DerivativesData<N>,
    v: &SVector<f64, N>,
    friction: Friction,
) {
    for i in 0..N {
        dd.mass_matrix[(i, i)] += model.armature[i];
    }
    if friction != Friction::None {
        let (f, slope) = friction.torque(model, v);
        dd.tau += f;
        for i in 0..N {
            dd.dtau_dv[(i, i)] += slope[i];
        }
    }
}

/// Forward pass: poses, base-frame joint motions, twists, accelerations,
/// body wrenches, and each joint's `dV`, `dA`.
#[inline(always)]
fn forward<const N: usize, const PRINCIPAL: bool>(
    model: &Model<N>,
    data: &mut Data<N>,
    dd: &mut DerivativesData<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    a: &SVector<f64, N>,
) {
    let a0 = Motion::new(-model.gravity, Vector3::zeros());
    for i in 0..N {
        let jk = &model.joints[i];
        let li = jk.placement_at(&model.placements[i], q[i]);
        let p = model.parents[i];
        let o = if p == BASE {
            li
        } else {
            data.o_m_i[p].compose(&li)
        };
        data.li_m_i[i] = li;
        data.o_m_i[i] = o;
        let axis = world_axis(jk, &o.rot);
        let s = if jk.is_revolute() {
            Motion::new(o.trans.cross(&axis), axis)
        } else {
            Motion::new(axis, Vector3::zeros())
        };
        let (vi, ai, dv, da) = if p == BASE {
            // v_λ = 0: dV = 0, dA = (−g) × S.
            let da = a0.cross(&s);
            (s * v[i], a0 + s * a[i], Motion::ZERO, da)
        } else {
            let (vp, ap) = (dd.ov[p], dd.oa[p]);
            let dv = vp.cross(&s);
            // v_i × S_i = v_λ × S_i = dV_i: the velocity-product term.
            let ai = ap + s * a[i] + dv * v[i];
            (vp + s * v[i], ai, dv, ap.cross(&s) + vp.cross(&dv))
        };
        let y = OriginInertia::new::<PRINCIPAL>(&o, &model.inertias[i]);
        let h = mul(&y, &vi);
        dd.fc[i] = mul(&y, &ai) + vi.cross_force(&h);
        dd.kc[i] = body_k(&y, &vi);
        dd.hc[i] = h;
        dd.yb[i] = y;
        dd.yc[i] = y;
        dd.s[i] = s;
        dd.ov[i] = vi;
        dd.oa[i] = ai;
        dd.dv[i] = dv;
        dd.da[i] = da;
    }
}

/// First backward pass, leaves to root: composites, `τ`, `M` and `∂τ/∂q̇`
/// (row `i` and column `i` over `i`'s subtree once its composites are
/// complete). Leaves every composite in place for [`q_columns`].
#[inline(always)]
fn composites<const N: usize>(model: &Model<N>, dd: &mut DerivativesData<N>) {
    // Joints neither ancestor nor descendant of each other do not couple; a
    // chain overwrites every entry, a tree leaves those zero.
    if (1..N).any(|i| model.parents[i] != i - 1) {
        dd.dtau_dq.fill(0.0);
        dd.dtau_dv.fill(0.0);
        dd.mass_matrix.fill(0.0);
    }
    for i in (0..N).rev() {
        let (s, dv) = (dd.s[i], dd.dv[i]);
        let (yc, hc, kc, fc) = (dd.yc[i], dd.hc[i], dd.kc[i], dd.fc[i]);
        dd.tau[i] = fc.dot(&s);
        let ys = mul(&yc, &s);
        let bts = hc.lin.cross(&s.lin) * 2.0 + sym_mul(&kc, &s.ang) + hc.ang.cross(&s.ang);
        let dfdv = b_mul(&hc, &kc, &s) + mul(&yc, &dv) * 2.0;
        dd.mass_matrix[(i, i)] = ys.dot(&s);
        dd.dtau_dv[(i, i)] = dfdv.dot(&s);
        for j in i + 1..model.subtree_end[i] {
            // Row i (j below i): S_iᵀ of the subtree-j wrench change.
            let mij = dd.ys[j].dot(&s);
            dd.mass_matrix[(i, j)] = mij;
            dd.mass_matrix[(j, i)] = mij;
            dd.dtau_dv[(i, j)] = dd.dfdv[j].dot(&s);
            // Column i (j moved by q̇_i): S_jᵀ (2 Yc_j dV_i + Bc_j S_i).
            dd.dtau_dv[(j, i)] = dd.ys[j].dot(&dv) * 2.0 + dd.bts[j].dot(&s.ang);
        }
        dd.ys[i] = ys;
        dd.bts[i] = bts;
        dd.dfdv[i] = dfdv;
        let p = model.parents[i];
        if p != BASE {
            dd.yc[p].add(&yc);
            dd.hc[p] += hc;
            for (a, b) in dd.kc[p].iter_mut().zip(kc) {
                *a += b;
            }
            dd.fc[p] += fc;
        }
    }
}

/// Second backward pass: `∂τ/∂q` from the composites. With `ACC`, `dd.fa`
/// holds body wrenches `I_k a_k` of accelerations not yet in the composite
/// wrenches (see [`aba_derivatives`]); they are summed here on the way up.
#[inline(always)]
fn q_columns<const N: usize, const ACC: bool>(model: &Model<N>, dd: &mut DerivativesData<N>) {
    for i in (0..N).rev() {
        let (s, dv, da) = (dd.s[i], dd.dv[i], dd.da[i]);
        let f = if ACC { dd.fc[i] + dd.fa[i] } else { dd.fc[i] };
        let dfdq = mul(&dd.yc[i], &da) + b_mul(&dd.hc[i], &dd.kc[i], &dv);
        dd.dtau_dq[(i, i)] = dfdq.dot(&s);
        for j in i + 1..model.subtree_end[i] {
            // Row i: S_iᵀ of the subtree-j wrench change per q_j.
            dd.dtau_dq[(i, j)] = dd.dfdq[j].dot(&s);
            // Column i (j moved rigidly by q_i): S_jᵀ (Yc_j dA_i + Bc_j dV_i).
            dd.dtau_dq[(j, i)] = dd.ys[j].dot(&da) + dd.bts[j].dot(&dv.ang);
        }
        dd.dfdq[i] = dfdq + s.cross_force(&f);
        if ACC {
            let p = model.parents[i];
            if p != BASE {
                let fa = dd.fa[i];
                dd.fa[p] += fa;
            }
        }
    }
}

/// Derivatives of forward dynamics at `(q, q̇, τ)`: `q̈` solves
/// `rnea(q, q̇, q̈) + friction(q̇) = τ` (the simulator's plant with
/// [`Friction::of_sim`]; [`crate::aba()`] with the friction subtracted), and
/// `∂q̈/∂x = −M⁻¹ ∂τ/∂x` at `(q, q̇, q̈)`, `∂q̈/∂τ = M⁻¹` (Pinocchio's
/// `computeABADerivatives`). Fills every result field of `dd` (`dd.tau` is
/// the inverse dynamics at `q̈`, i.e. `τ` up to rounding) and the poses of
/// `data`.
///
/// No ABA: the forward pass and the first backward pass of
/// [`rnea_derivatives`] at `q̈ = 0` give `M`, the bias `b(q, q̇)` and `∂τ/∂q̇`
/// (which does not depend on `q̈`); then `q̈ = M⁻¹ (τ − f − b)`, its share is
/// added to the accelerations and wrenches, and the `∂τ/∂q` pass runs once.
///
/// # Errors
/// [`crate::Error::Singular`] when the mass matrix is not positive definite
/// (massless bodies without armature), with the offending pivot.
pub fn aba_derivatives<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    dd: &mut DerivativesData<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    tau: &SVector<f64, N>,
    friction: Friction,
) -> Result<()> {
    let zero = SVector::zeros();
    if model.principal_inertias {
        forward::<N, true>(model, data, dd, q, v, &zero);
    } else {
        forward::<N, false>(model, data, dd, q, v, &zero);
    }
    composites(model, dd);
    add_armature_friction(model, dd, v, friction);
    // dd.tau is now the bias b(q, q̇) + friction.
    let bias = dd.tau;
    invert_spd(&dd.mass_matrix, &mut dd.minv)?;
    let ddq = dd.minv * (tau - bias);
    // The accelerations' share of every a-dependent quantity: base-frame
    // accelerations Σ S_k q̈_k, their body wrenches, and dA.
    let mut acc = [Motion::ZERO; N];
    for i in 0..N {
        let s = dd.s[i];
        let p = model.parents[i];
        let ap = if p == BASE { Motion::ZERO } else { acc[p] };
        acc[i] = ap + s * ddq[i];
        dd.oa[i] += acc[i];
        dd.da[i] += ap.cross(&s);
        dd.fa[i] = mul(&dd.yb[i], &acc[i]);
    }
    q_columns::<N, true>(model, dd);
    dd.tau = bias + dd.mass_matrix * ddq;
    dd.ddq = ddq;
    // In place, no temporaries: ddq_dx = −M⁻¹ dtau_dx.
    dd.ddq_dq.gemm(-1.0, &dd.minv, &dd.dtau_dq, 0.0);
    dd.ddq_dv.gemm(-1.0, &dd.minv, &dd.dtau_dv, 0.0);
    Ok(())
}

/// `out = M⁻¹` for a symmetric positive definite `M`, by `M = Lᵀ D L` (L unit
/// lower triangular; eliminating from the last joint up, as Featherstone's
/// LTDL does, so a depth-first tree causes no fill-in) and
/// `M⁻¹ = L⁻¹ D⁻¹ L⁻ᵀ`. Plain arrays: for N ≤ 12 this is several times faster
/// than a general Cholesky inverse.
fn invert_spd<const N: usize>(m: &SMatrix<f64, N, N>, out: &mut SMatrix<f64, N, N>) -> Result<()> {
    // Lower triangles, row-major: h[r][c] with c ≤ r.
    let mut h = [[0.0f64; N]; N];
    for r in 0..N {
        for c in 0..=r {
            h[r][c] = m[(r, c)];
        }
    }
    let mut dinv = [0.0f64; N];
    for k in (0..N).rev() {
        let d = h[k][k];
        if d.is_nan() || d <= 0.0 {
            return Err(Error::Singular {
                what: "mass matrix",
                value: d,
            });
        }
        let di = 1.0 / d;
        dinv[k] = di;
        // Down from k − 1: row k left of i still holds M's entries, not L's.
        for i in (0..k).rev() {
            let l = h[k][i] * di;
            if l != 0.0 {
                for j in 0..=i {
                    h[i][j] -= l * h[k][j];
                }
            }
            h[k][i] = l;
        }
    }
    // X = L⁻¹, unit lower triangular.
    let mut x = [[0.0f64; N]; N];
    for r in 0..N {
        x[r][r] = 1.0;
        for c in 0..r {
            let mut acc = h[r][c];
            for k in c + 1..r {
                acc += h[r][k] * x[k][c];
            }
            x[r][c] = -acc;
        }
    }
    // M⁻¹[r][c] = Σ_{k ≤ c} X[r][k] D⁻¹[k] X[c][k] for c ≤ r.
    for r in 0..N {
        for c in 0..=r {
            let mut acc = 0.0;
            for k in 0..=c {
                acc += x[r][k] * dinv[k] * x[c][k];
            }
            out[(r, c)] = acc;
            out[(c, r)] = acc;
        }
    }
    Ok(())
}
