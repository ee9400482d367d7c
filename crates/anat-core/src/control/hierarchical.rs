//! The paper's hierarchical sliding-mode law, eq. (24), evaluated in O(N) (derivation in
//! docs/hierarchical-on.md).

use super::{check_inputs, ControlLaw, ControlOutputOf, GainsOf};
use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::{check_finite, Error, Result};
use crate::friction;
use crate::joint::JointKind;
use crate::model::ModelOf;
use crate::model::BASE;
use crate::rnea::{
    backward, forward_body_kinematics, modified_forward_body, modified_forward_body_at,
};
use crate::spatial::{Force, Inertia, Motion, Se3};
use nalgebra::{Const, DefaultAllocator, Vector3};

/// Optional robust reaching term `k_i sat(S_i / φ_i)` (boundary layer φ), for
/// `D` joints.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Switching gains k_i ≥ 0 \[N·m or N\].
    pub k: VecD<D>,
    /// Boundary-layer widths φ_i > 0 \[rad/s or m/s\].
    pub phi: VecD<D>,
}

/// The robust term of `N` joints fixed at compile time.
pub type Robust<const N: usize> = RobustOf<Const<N>>;

impl<const N: usize> Copy for RobustOf<Const<N>> {}

/// Eq. (24) for every joint i, with every other joint at its desired value:
///
/// `τ_i = [B(q̄_i) a*_i + C(q̄_i, q̄̇_i) v*_i + G(q̄_i)]_i + F_i q̇_i + F_c,i tanh(q̇_d,i / v_eps) + Kd_i S_i`
///
/// The friction is the model's, viscous and Coulomb ([`friction::compensation`]:
/// the Coulomb part on the desired velocity, so it cannot chatter).
///
/// Each bracket is one modified Newton-Euler pass on the model at `q̄_i`, which
/// differs from `q_d` only in joint i. By default ([`Evaluation::Linear`]) all N
/// brackets come from one forward and one backward pass at the desired state
/// plus one body step per joint: O(N). [`Evaluation::SharedPrefix`] re-runs each
/// joint's subtree instead (N(N+1)/2 body steps for a chain).
///
/// Generic over the joint count `D`: [`Hierarchical<N>`] keeps every buffer
/// inline, `HierarchicalOf<Dyn>` sizes them once in [`HierarchicalOf::new`].
///
/// ```
/// use anat_core::control::{Controller, Evaluation, Gains, Hierarchical};
/// use anat_core::Model;
/// use nalgebra::SVector;
/// let m = Model::<5>::anat();
/// let (q, v) = (SVector::from([0.01, 0.4, 0.5, 0.5, 0.4]), SVector::repeat(0.1));
/// let qd = SVector::from([0.0, 0.4, 0.5, 0.5, 0.4]);
/// let z = SVector::zeros();
/// let fast = Hierarchical::new(&m, Gains::paper()).update(&q, &v, &qd, &z, &z).unwrap();
/// let reference = Hierarchical::new(&m, Gains::paper())
///     .with_evaluation(Evaluation::SharedPrefix)
///     .update(&q, &v, &qd, &z, &z)
///     .unwrap();
/// assert!((fast.tau - reference.tau).norm() < 1e-12 * reference.tau.norm());
/// ```
#[derive(Clone, Debug)]
pub struct HierarchicalOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    model: ModelOf<D>,
    data: DataOf<D>,
    gains: GainsOf<D>,
    gamma: VecD<D>,
    robust: Option<RobustOf<D>>,
    evaluation: Evaluation,
    li_d: D::Buf<Se3>,
    /// Body inertias as [`SymInertia`] (constant).
    y_body: D::Buf<SymInertia>,
    /// Subtree laws of the current step (trees; a chain carries one).
    law: D::Buf<SubtreeLaw>,
    /// How each body's placement turns with its joint (constant).
    turn: D::Buf<Turn>,
    /// Each parent's twist and acceleration at the desired state, in the
    /// child's frame at `q_d` (base: zero twist, gravity).
    parent_v: D::Buf<Motion>,
    parent_a: D::Buf<Motion>,
}

/// [`HierarchicalOf`] for `N` joints fixed at compile time.
pub type Hierarchical<const N: usize> = HierarchicalOf<Const<N>>;

impl<D: Dof> HierarchicalOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// The law on `model` (friction: the model's viscous and Coulomb, see
    /// [`friction::compensation`]) with `gains`.
    pub fn new(model: &ModelOf<D>, gains: GainsOf<D>) -> Self {
        let d = model.dim();
        Self {
            model: model.clone(),
            data: DataOf::new(model),
            gamma: gains.gamma(),
            gains,
            robust: None,
            evaluation: Evaluation::default(),
            li_d: d.buf_from_fn(|_| Se3::IDENTITY),
            y_body: d.buf_from_fn(|i| SymInertia::from_inertia(&model.inertias[i])),
            law: d.buf_from_fn(|_| SubtreeLaw::ZERO),
            turn: d.buf_from_fn(|i| Turn::of(&model.joints[i], &model.placements[i])),
            parent_v: d.buf_from_fn(|_| Motion::ZERO),
            parent_a: d.buf_from_fn(|_| Motion::ZERO),
        }
    }

    /// Choose how eq. (24) is evaluated (same torque, different cost).
    pub fn with_evaluation(mut self, evaluation: Evaluation) -> Self {
        self.evaluation = evaluation;
        self
    }

    /// The evaluation in use.
    pub fn evaluation(&self) -> Evaluation {
        self.evaluation
    }

    /// Add the robust switching term `k_i sat(S_i/φ_i)`.
    pub fn with_robust(mut self, robust: RobustOf<D>) -> Result<Self> {
        let n = self.model.dof();
        crate::error::check_len("robust k", robust.k.as_slice(), n)?;
        crate::error::check_len("robust phi", robust.phi.as_slice(), n)?;
        check_finite("robust k", robust.k.as_slice())?;
        check_finite("robust phi", robust.phi.as_slice())?;
        if let Some(k) = robust.k.iter().find(|k| **k < 0.0) {
            return Err(Error::OutOfRange {
                what: "robust k",
                value: *k,
                expected: ">= 0",
            });
        }
        if let Some(p) = robust.phi.iter().find(|p| **p <= 0.0) {
            return Err(Error::OutOfRange {
                what: "robust phi",
                value: *p,
                expected: "> 0",
            });
        }
        self.robust = Some(robust);
        Ok(self)
    }

    /// The gains.
    pub fn gains(&self) -> &GainsOf<D> {
        &self.gains
    }

    /// The robust term, if any.
    pub fn robust(&self) -> Option<&RobustOf<D>> {
        self.robust.as_ref()
    }

    /// The controller's model.
    pub fn model(&self) -> &ModelOf<D> {
        &self.model
    }
}

impl<D: Dof> ControlLaw<D> for HierarchicalOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn name(&self) -> &'static str {
        if self.robust.is_some() {
            "hierarchical_robust"
        } else {
            "hierarchical"
        }
    }

    fn dof(&self) -> usize {
        self.model.dof()
    }

    fn update_into(
        &mut self,
        q: &VecD<D>,
        v: &VecD<D>,
        q_d: &VecD<D>,
        v_d: &VecD<D>,
        a_d: &VecD<D>,
        out: &mut ControlOutputOf<D>,
    ) -> Result<()> {
        let n = self.model.dof();
        check_inputs(n, q, v, q_d, v_d, a_d, out)?;
        self.gains.check_dof(n)?;
        match self.evaluation {
            Evaluation::Linear => self.equivalent_linear(q, v, q_d, v_d, a_d, &mut out.equivalent),
            Evaluation::SharedPrefix => {
                self.equivalent_shared_prefix(q, v, q_d, v_d, a_d, &mut out.equivalent)
            }
        }
        for i in 0..n {
            let s = (v_d[i] - v[i]) + self.gamma[i] * (q_d[i] - q[i]);
            let mut sw = self.gains.kd[i] * s;
            if let Some(r) = &self.robust {
                sw += r.k[i] * (s / r.phi[i]).clamp(-1.0, 1.0);
            }
            out.sliding[i] = s;
            out.switching[i] = sw;
            out.tau[i] = out.equivalent[i] + sw;
        }
        Ok(())
    }
}

impl<D: Dof> HierarchicalOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// The equivalent torque (eq. 24 without `Kd S`), joint by joint from the
    /// subtree laws of one backward pass ([`Evaluation::Linear`]), into `eq`.
    fn equivalent_linear(
        &mut self,
        q: &VecD<D>,
        v: &VecD<D>,
        q_d: &VecD<D>,
        v_d: &VecD<D>,
        a_d: &VecD<D>,
        eq: &mut VecD<D>,
    ) {
        let (m, d) = (&self.model, &mut self.data);
        let n = m.dof();
        let a0 = Motion::new(-m.gravity, nalgebra::Vector3::zeros());
        // Desired-state kinematics: every ancestor of joint i is there in q̄_i.
        for i in 0..n {
            let p = m.parents[i];
            let (pv, pa) = if p == BASE {
                (Motion::ZERO, a0)
            } else {
                (d.v[p], d.a[p])
            };
            let (pl, parent) = (&m.placements[i], p != BASE);
            let (qd, vd, ad) = (q_d[i], v_d[i], a_d[i]);
            macro_rules! step {
                ($k:expr, $t:expr) => {
                    forward_step($k, $t, pl, parent, &pv, &pa, qd, vd, ad)
                };
            }
            // Each common kind on its own copy, where every match on the kind folds.
            let f = match (m.joints[i], self.turn[i]) {
                (JointKind::RevoluteX, Turn::X) => step!(&JointKind::RevoluteX, Turn::X),
                (JointKind::RevoluteY, Turn::Y) => step!(&JointKind::RevoluteY, Turn::Y),
                (JointKind::RevoluteZ, Turn::Z) => step!(&JointKind::RevoluteZ, Turn::Z),
                (JointKind::PrismaticZ, Turn::Fixed) => step!(&JointKind::PrismaticZ, Turn::Fixed),
                (k, t) => step!(&k, t),
            };
            d.li_m_i[i] = f.li;
            self.parent_v[i] = f.pv;
            self.parent_a[i] = f.pa;
            d.v[i] = f.v;
            d.a[i] = f.a;
            if !m.chain {
                self.law[i] = SubtreeLaw::body(self.y_body[i]);
            }
        }
        // Descending i: when body i is reached every child has added its law
        // (a chain's one child hands it over in `carry`).
        let mut carry = SubtreeLaw::ZERO;
        for i in (0..n).rev() {
            let g = self.gamma[i];
            let (e, ed) = (q_d[i] - q[i], v_d[i] - v[i]);
            let r = JointRates {
                delta: -e,
                v: v[i],
                wr: v_d[i] + g * e,
                ar: a_d[i] + g * ed,
                vd: v_d[i],
                ad: a_d[i],
            };
            let p = m.parents[i];
            let leaf = m.subtree_end[i] == i + 1;
            let law = if !m.chain {
                self.law[i]
            } else if leaf {
                SubtreeLaw::body(self.y_body[i])
            } else {
                carry.with_body(&self.y_body[i])
            };
            let (pv, pa, x) = (&self.parent_v[i], &self.parent_a[i], &d.li_m_i[i]);
            let parent = p != BASE;
            macro_rules! step {
                ($k:expr, $t:expr) => {
                    backward_step($k, $t, &law, leaf, parent, pv, pa, &r, x)
                };
            }
            // As in the forward pass: one copy per common kind.
            let (tau, up) = match (m.joints[i], self.turn[i]) {
                (JointKind::RevoluteX, Turn::X) => step!(&JointKind::RevoluteX, Turn::X),
                (JointKind::RevoluteY, Turn::Y) => step!(&JointKind::RevoluteY, Turn::Y),
                (JointKind::RevoluteZ, Turn::Z) => step!(&JointKind::RevoluteZ, Turn::Z),
                (JointKind::PrismaticZ, Turn::Fixed) => step!(&JointKind::PrismaticZ, Turn::Fixed),
                (k, t) => step!(&k, t),
            };
            eq[i] = tau + m.armature[i] * r.ar + friction::compensation(m, i, v[i], v_d[i]);
            if parent {
                if m.chain {
                    carry = up;
                } else {
                    self.law[p].add(&up);
                }
            }
        }
    }

    /// The equivalent torque by one modified Newton-Euler pass per joint over
    /// its subtree, sharing the desired-state prefix ([`Evaluation::SharedPrefix`]).
    fn equivalent_shared_prefix(
        &mut self,
        q: &VecD<D>,
        v: &VecD<D>,
        q_d: &VecD<D>,
        v_d: &VecD<D>,
        a_d: &VecD<D>,
        eq: &mut VecD<D>,
    ) {
        let (m, d) = (&self.model, &mut self.data);
        let n = m.dof();
        let a0 = Motion::new(-m.gravity, nalgebra::Vector3::zeros());
        // Shared pass: every body at the desired state. Its wrenches are never
        // used (each joint's pass recomputes its own subtree), so skip them.
        for i in 0..n {
            forward_body_kinematics(m, d, i, q_d[i], v_d[i], a_d[i], &a0);
            self.li_d[i] = d.li_m_i[i];
        }
        // Descending i: the pass for joint i only writes bodies ≥ i, so the
        // desired-state values of its ancestors are still in place.
        for i in (0..n).rev() {
            let g = self.gamma[i];
            let (e, ed) = (q_d[i] - q[i], v_d[i] - v[i]);
            modified_forward_body(m, d, i, q[i], v[i], v_d[i] + g * e, a_d[i] + g * ed, &a0);
            let end = m.subtree_end[i];
            for j in i + 1..end {
                modified_forward_body_at(m, d, j, self.li_d[j], v_d[j], v_d[j], a_d[j], &a0);
            }
            backward(m, d, i, end);
            // Row i of diag(armature)·a*_i: only joint i's own reference acceleration.
            eq[i] = d.tau[i]
                + m.armature[i] * (a_d[i] + g * ed)
                + friction::compensation(m, i, v[i], v_d[i]);
        }
    }
}

/// What [`forward_step`] gives for body i at the desired state.
struct Forward {
    /// `parent_M_i(q_d)`.
    li: Se3,
    /// The parent's twist and acceleration in body i's frame (base: zero, gravity).
    pv: Motion,
    pa: Motion,
    /// Body i's twist and acceleration.
    v: Motion,
    a: Motion,
}

/// Body i at the desired state from its parent's twist `pv` and acceleration
/// `pa` (`parent` false: the base's, zero twist and gravity). A placement that
/// turns about one axis (`turn`) is built and applied as that turn.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn forward_step(
    jk: &JointKind,
    turn: Turn,
    placement: &Se3,
    parent: bool,
    pv: &Motion,
    pa: &Motion,
    q: f64,
    qd: f64,
    qdd: f64,
) -> Forward {
    let (li, pv, pa) = match turn {
        Turn::X => turn_placement::<1, 2>(placement, q, parent, pv, pa),
        Turn::Y => turn_placement::<2, 0>(placement, q, parent, pv, pa),
        Turn::Z => turn_placement::<0, 1>(placement, q, parent, pv, pa),
        Turn::Fixed | Turn::General => {
            let li = jk.placement_at(placement, q);
            let pv = if parent {
                li.act_inv_motion(pv)
            } else {
                Motion::ZERO
            };
            (li, pv, li.act_inv_motion(pa))
        }
    };
    if !parent {
        return Forward {
            li,
            pv,
            pa,
            v: jk.motion(qd),
            a: pa + jk.motion(qdd),
        };
    }
    let v = pv + jk.motion(qd);
    let a = pa + jk.motion(qdd) + jk.cross_motion(&v, qd);
    Forward { li, pv, pa, v, a }
}

/// `parent_M_i(q) = (R_K(q), p)` for an unrotated placement `(1, p)` and a
/// revolute joint about `e_K` (`(I, J, K)` cyclic), and the parent's motions
/// `pv` (if `parent`; else zero) and `pa` in body i's frame.
#[inline(always)]
fn turn_placement<const I: usize, const J: usize>(
    placement: &Se3,
    q: f64,
    parent: bool,
    pv: &Motion,
    pa: &Motion,
) -> (Se3, Motion, Motion) {
    let (s, c) = crate::math::sincos(q);
    let mut rot = nalgebra::Matrix3::identity();
    rot[(I, I)] = c;
    rot[(J, I)] = s;
    rot[(I, J)] = -s;
    rot[(J, J)] = c;
    let p = &placement.trans;
    let pv = if parent {
        inv_turned::<I, J>(p, s, c, pv)
    } else {
        Motion::ZERO
    };
    (Se3::new(rot, *p), pv, inv_turned::<I, J>(p, s, c, pa))
}

/// `x⁻¹ m = Rᵀ (lin − p × ang, ang)` for `x = (R_K(θ), p)`. (Helpers here are
/// functions, not closures: closures are not always inlined.)
#[inline(always)]
fn inv_turned<const I: usize, const J: usize>(
    p: &Vector3<f64>,
    s: f64,
    c: f64,
    m: &Motion,
) -> Motion {
    Motion::new(
        turn_vec::<I, J>(&(m.lin - p.cross(&m.ang)), -s, c),
        turn_vec::<I, J>(&m.ang, -s, c),
    )
}

/// Joint i's rates for [`backward_step`]: `q_i − q_d,i`, `q̇_i`, the reference
/// rate and acceleration `q̇_d + γ e`, `q̈_d + γ ė`, and `q̇_d`, `q̈_d`.
#[derive(Clone, Copy)]
struct JointRates {
    delta: f64,
    v: f64,
    wr: f64,
    ar: f64,
    vd: f64,
    ad: f64,
}

/// Joint i's torque (without armature and friction) from its subtree's
/// `law`, and, if `parent`, the law its parent gets, in the parent's frame
/// (`x = parent_M_i(q_d)`).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn backward_step(
    jk: &JointKind,
    turn: Turn,
    law: &SubtreeLaw,
    leaf: bool,
    parent: bool,
    pv: &Motion,
    pa: &Motion,
    r: &JointRates,
    x: &Se3,
) -> (f64, SubtreeLaw) {
    // Body i's own motion at the measured q_i, q̇_i (its parent at the
    // desired state, where reference and actual twists coincide): the
    // parent's motion in body i's frame at q_d, turned (or shifted) by
    // q_i − q_d,i.
    let (vi, wi, ai) = if !parent {
        let [a] = to_measured(jk, r.delta, &[*pa]);
        (jk.motion(r.v), jk.motion(r.wr), a + jk.motion(r.ar))
    } else {
        let [v0, a] = to_measured(jk, r.delta, &[*pv, *pa]);
        let wi = v0 + jk.motion(r.wr);
        let ai = a + jk.motion(r.ar) + jk.cross_motion(&wi, r.v);
        (v0 + jk.motion(r.v), wi, ai)
    };
    let (tau, up) = if leaf {
        law.step::<true>(jk, &vi, &wi, &ai, parent, r.vd, r.ad)
    } else {
        law.step::<false>(jk, &vi, &wi, &ai, parent, r.vd, r.ad)
    };
    if parent {
        (tau, up.transported(x, turn))
    } else {
        (tau, up)
    }
}

/// How [`HierarchicalOf`] evaluates eq. (24). Both give the same torque
/// (to rounding); they differ only in cost.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Evaluation {
    /// One forward pass at the desired state, one backward pass building each
    /// subtree's affine-plus-bilinear wrench law, one evaluation per joint:
    /// O(N) body steps (the derivation is in `docs/hierarchical-on.md`).
    #[default]
    Linear,
    /// One shared forward pass, then each joint re-runs its own subtree:
    /// N(N+1)/2 body steps for a chain. Kept as the reference.
    SharedPrefix,
}

/// A symmetric spatial-inertia-like operator in body coordinates, about the
/// frame origin: `Y u = (m u_lin − c × u_ang, J u_ang + c × u_lin)`. Rigid-body
/// inertias (`m`, first moment `c = m·com`, `J` about the origin) and their time
/// derivatives under a rigid motion (`m = 0`) both have this form, and both
/// transform the same way between frames.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct SymInertia {
    m: f64,
    c: Vector3<f64>,
    /// xx, yy, zz, xy, xz, yz.
    j: [f64; 6],
}

impl SymInertia {
    const ZERO: Self = Self {
        m: 0.0,
        c: Vector3::new(0.0, 0.0, 0.0),
        j: [0.0; 6],
    };

    fn from_inertia(y: &Inertia) -> Self {
        let (m, p) = (y.mass, y.com);
        let i = &y.rot_inertia;
        let c = p * m;
        // Parallel axis: J = I_com + m(|p|² 1 − p pᵀ).
        Self {
            m,
            c,
            j: [
                i[(0, 0)] + c.y * p.y + c.z * p.z,
                i[(1, 1)] + c.x * p.x + c.z * p.z,
                i[(2, 2)] + c.x * p.x + c.y * p.y,
                i[(0, 1)] - c.x * p.y,
                i[(0, 2)] - c.x * p.z,
                i[(1, 2)] - c.y * p.z,
            ],
        }
    }

    #[inline(always)]
    fn j_mul(&self, w: &Vector3<f64>) -> Vector3<f64> {
        let [xx, yy, zz, xy, xz, yz] = self.j;
        Vector3::new(
            xx * w.x + xy * w.y + xz * w.z,
            xy * w.x + yy * w.y + yz * w.z,
            xz * w.x + yz * w.y + zz * w.z,
        )
    }

    /// `Y u` (a wrench).
    #[inline(always)]
    fn mul_motion(&self, u: &Motion) -> Force {
        Force {
            lin: u.lin * self.m - self.c.cross(&u.ang),
            ang: self.j_mul(&u.ang) + self.c.cross(&u.lin),
        }
    }

    /// `Y S` for the unit motion `S` of `jk`: a column of `Y`, read off for
    /// the axis-aligned kinds.
    #[inline(always)]
    fn mul_axis(&self, jk: &JointKind) -> Force {
        let (c, [xx, yy, zz, xy, xz, yz]) = (&self.c, self.j);
        match jk {
            JointKind::RevoluteX => {
                Force::new(Vector3::new(0.0, -c.z, c.y), Vector3::new(xx, xy, xz))
            }
            JointKind::RevoluteY => {
                Force::new(Vector3::new(c.z, 0.0, -c.x), Vector3::new(xy, yy, yz))
            }
            JointKind::RevoluteZ => {
                Force::new(Vector3::new(-c.y, c.x, 0.0), Vector3::new(xz, yz, zz))
            }
            JointKind::PrismaticZ => {
                Force::new(Vector3::new(0.0, 0.0, self.m), Vector3::new(c.y, -c.x, 0.0))
            }
            _ => self.mul_motion(&jk.motion(1.0)),
        }
    }

    /// [`SymInertia::rate`] for the unit motion `S` of `jk`, written out for
    /// the axis-aligned kinds (`ω = e_a`: `J̇ = ê_a J − J ê_a`, `ċ = e_a × c`;
    /// `v = e_z`: `ċ = m e_z`, `J̇ = 2 c_z 1 − c e_zᵀ − e_z cᵀ`).
    #[inline(always)]
    fn rate_axis(&self, jk: &JointKind) -> Self {
        let (c, m, [xx, yy, zz, xy, xz, yz]) = (&self.c, self.m, self.j);
        let (cv, j) = match jk {
            JointKind::RevoluteX => (
                Vector3::new(0.0, -c.z, c.y),
                [0.0, -2.0 * yz, 2.0 * yz, -xz, xy, yy - zz],
            ),
            JointKind::RevoluteY => (
                Vector3::new(c.z, 0.0, -c.x),
                [2.0 * xz, 0.0, -2.0 * xz, yz, zz - xx, -xy],
            ),
            JointKind::RevoluteZ => (
                Vector3::new(-c.y, c.x, 0.0),
                [-2.0 * xy, 2.0 * xy, 0.0, xx - yy, -yz, xz],
            ),
            JointKind::PrismaticZ => (
                Vector3::new(0.0, 0.0, m),
                [2.0 * c.z, 2.0 * c.z, 0.0, 0.0, -c.x, -c.y],
            ),
            _ => return self.rate(&jk.motion(1.0)),
        };
        Self { m: 0.0, c: cv, j }
    }

    /// `k Y`.
    #[inline(always)]
    fn scaled(&self, k: f64) -> Self {
        Self {
            m: self.m * k,
            c: self.c * k,
            j: [
                self.j[0] * k,
                self.j[1] * k,
                self.j[2] * k,
                self.j[3] * k,
                self.j[4] * k,
                self.j[5] * k,
            ],
        }
    }

    #[inline(always)]
    fn add(&mut self, o: &Self) {
        self.m += o.m;
        self.c += o.c;
        for k in 0..6 {
            self.j[k] += o.j[k];
        }
    }

    /// `d/dt Y` for the body set moving with twist `s` (this frame's
    /// coordinates): `s ×* Y − Y (s ×)`, in parameters
    /// `ṁ = 0, ċ = m v + ω × c, J̇ = ω̂J − Jω̂ − (c vᵀ + v cᵀ − 2 (c·v) 1)`.
    #[inline(always)]
    fn rate(&self, s: &Motion) -> Self {
        let (v, w) = (&s.lin, &s.ang);
        let c = &self.c;
        let [xx, yy, zz, xy, xz, yz] = self.j;
        // K = ω̂J; ω̂J − Jω̂ = K + Kᵀ (J symmetric, ω̂ skew).
        let (wx, wy, wz) = (w.x, w.y, w.z);
        let k = |r: usize, col: usize| -> f64 {
            // Row r of ω̂ times column col of J.
            let jc = match col {
                0 => [xx, xy, xz],
                1 => [xy, yy, yz],
                _ => [xz, yz, zz],
            };
            match r {
                0 => -wz * jc[1] + wy * jc[2],
                1 => wz * jc[0] - wx * jc[2],
                _ => -wy * jc[0] + wx * jc[1],
            }
        };
        let cv = 2.0 * c.dot(v);
        Self {
            m: 0.0,
            c: v * self.m + w.cross(c),
            j: [
                2.0 * k(0, 0) - 2.0 * c.x * v.x + cv,
                2.0 * k(1, 1) - 2.0 * c.y * v.y + cv,
                2.0 * k(2, 2) - 2.0 * c.z * v.z + cv,
                k(0, 1) + k(1, 0) - (c.x * v.y + v.x * c.y),
                k(0, 2) + k(2, 0) - (c.x * v.z + v.x * c.z),
                k(1, 2) + k(2, 1) - (c.y * v.z + v.y * c.z),
            ],
        }
    }

    /// The same operator in a frame turned by `r` (same origin): `c' = R c`,
    /// `J' = R J Rᵀ`.
    #[inline(always)]
    fn rotated(&self, r: &nalgebra::Matrix3<f64>) -> Self {
        let [xx, yy, zz, xy, xz, yz] = self.j;
        let (r00, r01) = (r[(0, 0)], r[(0, 1)]);
        let (r10, r11, r12) = (r[(1, 0)], r[(1, 1)], r[(1, 2)]);
        let (r20, r21, r22) = (r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        // R J Rᵀ as in `crba::OriginInertia::new`: J − zz 1 = L Eᵀ − ½[w]×, so
        // rows 1, 2 of R L, the skew part from R w, and (0, 0) from the trace
        // (30 products, against 45 for R (J Rᵀ)).
        let (l00, l11, l20, l21) = (xx - zz, yy - zz, 2.0 * xz, 2.0 * yz);
        let p10 = r10 * l00 + r11 * xy + r12 * l20;
        let p11 = r10 * xy + r11 * l11 + r12 * l21;
        let p20 = r20 * l00 + r21 * xy + r22 * l20;
        let p21 = r20 * xy + r21 * l11 + r22 * l21;
        let rot11 = p10 * r10 + p11 * r11;
        let rot22 = p20 * r20 + p21 * r21;
        let rot10 = p10 * r00 + p11 * r01 - (yz * r20 - xz * r21);
        let rot20 = p20 * r00 + p21 * r01 + (yz * r10 - xz * r11);
        let rot21 = p20 * r10 + p21 * r11 - (yz * r00 - xz * r01);
        let rot00 = l00 + l11 - rot11 - rot22;
        Self {
            m: self.m,
            c: r * self.c,
            j: [rot00 + zz, rot11 + zz, rot22 + zz, rot10, rot20, rot21],
        }
    }

    /// [`SymInertia::rotated`] for `R = R_K(θ)`, `(s, c) = (sin θ, cos θ)`,
    /// `(I, J, K)` cyclic: only the `I, J` block turns (by 2θ) and the `IK`,
    /// `JK` entries by θ (11 products).
    #[inline(always)]
    fn turned<const I: usize, const J: usize, const K: usize>(&self, s: f64, c: f64) -> Self {
        let j = &self.j;
        let (a, b, h) = (j[jix(I, I)], j[jix(J, J)], j[jix(I, J)]);
        let (ik, jk) = (j[jix(I, K)], j[jix(J, K)]);
        // cos 2θ, sin 2θ; (J'_II, J'_JJ) = mean ± (cos 2θ half − sin 2θ J_IJ).
        let (c2, s2) = ((c - s) * (c + s), 2.0 * (c * s));
        let (mean, half) = (0.5 * (a + b), 0.5 * (a - b));
        let u = c2 * half - s2 * h;
        let mut out = [0.0; 6];
        out[jix(I, I)] = mean + u;
        out[jix(J, J)] = mean - u;
        out[jix(I, J)] = s2 * half + c2 * h;
        out[jix(I, K)] = c * ik - s * jk;
        out[jix(J, K)] = s * ik + c * jk;
        out[jix(K, K)] = j[jix(K, K)];
        Self {
            m: self.m,
            c: turn_vec::<I, J>(&self.c, s, c),
            j: out,
        }
    }

    /// The same operator about a point `−p` away in the same axes (this
    /// frame's origin at `p`): `c' = c + m p`,
    /// `J' = J − (p cᵀ + c pᵀ − 2 (p·c) 1) − m (p pᵀ − |p|² 1)`. `MASS` false:
    /// `m` is known to be zero (a rate), its terms are skipped.
    #[inline(always)]
    fn shifted<const MASS: bool>(&self, p: &Vector3<f64>) -> Self {
        let (c, m) = (&self.c, self.m);
        let [xx, yy, zz, xy, xz, yz] = self.j;
        // Diagonal: −2 p_a c_a + 2 p·c − m p_a² + m|p|² = 2(p·c − p_a c_a) + m(|p|² − p_a²).
        let pc = p.dot(c);
        let mut j = [
            xx + 2.0 * (pc - p.x * c.x),
            yy + 2.0 * (pc - p.y * c.y),
            zz + 2.0 * (pc - p.z * c.z),
            xy - (p.x * c.y + c.x * p.y),
            xz - (p.x * c.z + c.x * p.z),
            yz - (p.y * c.z + c.y * p.z),
        ];
        if !MASS {
            return Self { m, c: *c, j };
        }
        let pp = p.norm_squared();
        j[0] += m * (pp - p.x * p.x);
        j[1] += m * (pp - p.y * p.y);
        j[2] += m * (pp - p.z * p.z);
        j[3] -= m * p.x * p.y;
        j[4] -= m * p.x * p.z;
        j[5] -= m * p.y * p.z;
        Self { m, c: c + p * m, j }
    }
}

/// Index of `J_ab` in [`SymInertia`]'s `j` (xx, yy, zz, xy, xz, yz).
#[inline(always)]
const fn jix(a: usize, b: usize) -> usize {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    if lo == hi {
        lo
    } else if lo == 0 {
        2 + hi
    } else {
        5
    }
}

/// [`SubtreeLaw::axis_terms`].
#[derive(Clone, Copy, Debug)]
struct AxisTerms {
    ys: Force,
    ds: Force,
    sh: Force,
}

/// Per subtree, in its root body's frame at the desired state: the wrench the
/// subtree of body `i` exerts through joint i, as a function of body i's own
/// motion `(V, W, A)` (twist, reference twist, reference acceleration), is
///
/// `F = Y (A + ½ V×W) + ½ (V ×* Y W + W ×* Y V) + ½ (Ẏ U + U ×* h) + F₀`, `U = V + W`,
///
/// `Y` the composite inertia, `Ẏ` its rate and `h` the momentum of the
/// subtree's motion relative to body i, `F₀` the wrench of that relative
/// motion alone.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SubtreeLaw {
    y: SymInertia,
    y_dot: SymInertia,
    h: Force,
    f0: Force,
}

impl SubtreeLaw {
    const ZERO: Self = Self {
        y: SymInertia::ZERO,
        y_dot: SymInertia::ZERO,
        h: Force::ZERO,
        f0: Force::ZERO,
    };

    /// A leaf: the body alone (nothing moves relative to it).
    #[inline(always)]
    fn body(y: SymInertia) -> Self {
        Self { y, ..Self::ZERO }
    }

    /// This law (a chain's only child's, already in the parent's frame) plus
    /// the parent body's own inertia `y`.
    #[inline(always)]
    fn with_body(&self, y: &SymInertia) -> Self {
        let mut out = *self;
        out.y.add(y);
        out
    }

    /// Joint i's torque `Sᵀ F(V, W, A)` and, if `lift` (body i has a parent),
    /// the law its parent gets, still in body i's frame
    /// ([`SubtreeLaw::transported`] moves it). `LEAF`: `Ẏ`, `h`, `F₀` are zero.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn step<const LEAF: bool>(
        &self,
        jk: &JointKind,
        v: &Motion,
        w: &Motion,
        a: &Motion,
        lift: bool,
        qd: f64,
        qdd: f64,
    ) -> (f64, SubtreeLaw) {
        let t = self.axis_terms::<LEAF>(jk);
        let tau = self.torque::<LEAF>(&t, jk, v, w, a);
        let up = if lift {
            self.lifted::<LEAF>(&t, jk, qd, qdd)
        } else {
            Self::ZERO
        };
        (tau, up)
    }

    /// `Y S`, `Ẏ S` and `S ×* h` for the unit motion `S` of the subtree's
    /// own joint: shared by that joint's torque and the law its parent gets.
    #[inline(always)]
    fn axis_terms<const LEAF: bool>(&self, jk: &JointKind) -> AxisTerms {
        AxisTerms {
            ys: self.y.mul_axis(jk),
            ds: if LEAF {
                Force::ZERO
            } else {
                self.y_dot.mul_axis(jk)
            },
            sh: if LEAF {
                Force::ZERO
            } else {
                axis_cross_force(jk, &self.h)
            },
        }
    }

    /// `Sᵀ F(V, W, A)`, the joint's torque, without forming `F`: by the
    /// symmetry of `Y` and `Ẏ` and `⟨m ×* f, n⟩ = −⟨f, m × n⟩`,
    /// `Sᵀ F = ⟨Y S, A + ½ V×W⟩ − ½ (⟨Y W, V×S⟩ + ⟨Y V, W×S⟩) + ½ ⟨Ẏ S − S ×* h, V + W⟩ + Sᵀ F₀`.
    #[inline(always)]
    fn torque<const LEAF: bool>(
        &self,
        t: &AxisTerms,
        jk: &JointKind,
        v: &Motion,
        w: &Motion,
        a: &Motion,
    ) -> f64 {
        let yv = self.y.mul_motion(v);
        let yw = self.y.mul_motion(w);
        let tau = axis_dot(jk, &t.ys, &(*a + v.cross(w) * 0.5))
            - 0.5 * (dot_cross_axis(jk, &yw, v) + dot_cross_axis(jk, &yv, w));
        if LEAF {
            return tau;
        }
        let u = *v + *w;
        // ⟨S ×* h, U⟩ = ⟨h, U × S⟩.
        tau + 0.5 * (axis_dot(jk, &t.ds, &u) - dot_cross_axis(jk, &self.h, &u))
            + jk.project(&self.f0)
    }

    /// This subtree's law as part of its parent's, before the change of frame:
    /// joint `jk` moves the subtree relative to the parent body with the
    /// desired rate `q̇_d` and acceleration `q̈_d` (`s = S q̇_d`, `a = S q̈_d`),
    /// so `Y' = Y`, `Ẏ' = Ẏ + d/dt_s Y`, `h' = h + Y s`,
    /// `F₀' = F₀ + Y a + s ×* (Y s) + Ẏ s + s ×* h` (still in body i's frame).
    #[inline(always)]
    fn lifted<const LEAF: bool>(&self, t: &AxisTerms, jk: &JointKind, qd: f64, qdd: f64) -> Self {
        let ys_qd = t.ys * qd;
        let mut f0 = t.ys * qdd + axis_cross_force(jk, &ys_qd) * qd;
        let mut y_dot = self.y.rate_axis(jk).scaled(qd);
        let mut h = ys_qd;
        if !LEAF {
            f0 += self.f0 + (t.ds + t.sh) * qd;
            y_dot.add(&self.y_dot);
            h += self.h;
        }
        SubtreeLaw {
            y: self.y,
            y_dot,
            h,
            f0,
        }
    }

    /// The law in the parent's frame, `x = parent_M_self` (at `q_d`), turning
    /// as `turn` says.
    #[inline(always)]
    fn transported(&self, x: &Se3, turn: Turn) -> Self {
        let r = &x.rot;
        match turn {
            // x.rot = R_axis(q_d): its cosine and sine are entries of it.
            Turn::X => self
                .turned::<1, 2, 0>(r[(2, 1)], r[(1, 1)])
                .shifted(&x.trans),
            Turn::Y => self
                .turned::<2, 0, 1>(r[(0, 2)], r[(2, 2)])
                .shifted(&x.trans),
            Turn::Z => self
                .turned::<0, 1, 2>(r[(1, 0)], r[(0, 0)])
                .shifted(&x.trans),
            Turn::Fixed => self.shifted(&x.trans),
            Turn::General => SubtreeLaw {
                y: self.y.rotated(r),
                y_dot: self.y_dot.rotated(r),
                h: Force::new(r * self.h.lin, r * self.h.ang),
                f0: Force::new(r * self.f0.lin, r * self.f0.ang),
            }
            .shifted(&x.trans),
        }
    }

    /// Every term rotated by `R_K(θ)` (`(s, c) = (sin θ, cos θ)`, `(I, J, K)` cyclic).
    #[inline(always)]
    fn turned<const I: usize, const J: usize, const K: usize>(&self, s: f64, c: f64) -> Self {
        SubtreeLaw {
            y: self.y.turned::<I, J, K>(s, c),
            y_dot: self.y_dot.turned::<I, J, K>(s, c),
            h: turn_force::<I, J>(&self.h, s, c),
            f0: turn_force::<I, J>(&self.f0, s, c),
        }
    }

    /// Every term seen from a frame with the same axes, where this one's
    /// origin is at `p`.
    #[inline(always)]
    fn shifted(&self, p: &Vector3<f64>) -> Self {
        SubtreeLaw {
            y: self.y.shifted::<true>(p),
            // Ẏ is massless (ṁ = 0).
            y_dot: self.y_dot.shifted::<false>(p),
            h: shift_force(p, &self.h),
            f0: shift_force(p, &self.f0),
        }
    }

    #[inline(always)]
    fn add(&mut self, o: &SubtreeLaw) {
        self.y.add(&o.y);
        self.y_dot.add(&o.y_dot);
        self.h += o.h;
        self.f0 += o.f0;
    }
}

/// How `parent_M_i(q) = placement · joint(q)` rotates: an axis-aligned
/// revolute joint on an unrotated placement (URDF `rpy="0 0 0"`) turns about
/// its axis only, a prismatic joint on one not at all; their transforms then
/// skip most of a general rotation's products.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Turn {
    X,
    Y,
    Z,
    Fixed,
    General,
}

impl Turn {
    fn of(jk: &JointKind, placement: &Se3) -> Self {
        if placement.rot != nalgebra::Matrix3::identity() {
            return Self::General;
        }
        match jk {
            JointKind::RevoluteX => Self::X,
            JointKind::RevoluteY => Self::Y,
            JointKind::RevoluteZ => Self::Z,
            JointKind::Revolute(_) => Self::General,
            JointKind::PrismaticX
            | JointKind::PrismaticY
            | JointKind::PrismaticZ
            | JointKind::Prismatic(_) => Self::Fixed,
        }
    }
}

/// `R_K(θ) u` for `(I, J, K)` cyclic: `R e_I = c e_I + s e_J`, `R e_J = c e_J − s e_I`.
#[inline(always)]
fn turn_vec<const I: usize, const J: usize>(u: &Vector3<f64>, s: f64, c: f64) -> Vector3<f64> {
    let mut o = *u;
    o[I] = c * u[I] - s * u[J];
    o[J] = s * u[I] + c * u[J];
    o
}

/// [`turn_vec`] on both parts of a wrench.
#[inline(always)]
fn turn_force<const I: usize, const J: usize>(f: &Force, s: f64, c: f64) -> Force {
    Force::new(
        turn_vec::<I, J>(&f.lin, s, c),
        turn_vec::<I, J>(&f.ang, s, c),
    )
}

/// A wrench seen from a point `−p` away (same axes): `(lin, ang + p × lin)`.
#[inline(always)]
fn shift_force(p: &Vector3<f64>, f: &Force) -> Force {
    Force::new(f.lin, f.ang + p.cross(&f.lin))
}

/// Motions in body i's frame at `q_d,i` re-expressed in its frame at
/// `q_i = q_d,i + δ`: `placement · joint(q_d + δ) = placement · joint(q_d) · joint(δ)`
/// for every kind, so `joint(δ)⁻¹` applies (a turn about the axis, or a shift
/// along it).
#[inline(always)]
fn to_measured<const M: usize>(jk: &JointKind, delta: f64, ms: &[Motion; M]) -> [Motion; M] {
    let mut out = *ms;
    match jk {
        JointKind::RevoluteX => turn_back::<1, 2, M>(&mut out, delta),
        JointKind::RevoluteY => turn_back::<2, 0, M>(&mut out, delta),
        JointKind::RevoluteZ => turn_back::<0, 1, M>(&mut out, delta),
        JointKind::Revolute(a) => {
            let rt = crate::joint::axis_angle(a, delta).transpose();
            for m in out.iter_mut() {
                *m = Motion::new(rt * m.lin, rt * m.ang);
            }
        }
        // joint(δ)⁻¹ shifts the origin by −δ a: lin − (δ a) × ang = lin + (m × S δ)_lin.
        _ => {
            for m in out.iter_mut() {
                *m += jk.cross_motion(m, delta);
            }
        }
    }
    out
}

/// `R_K(δ)ᵀ` applied to each motion, `(I, J, K)` cyclic.
#[inline(always)]
fn turn_back<const I: usize, const J: usize, const M: usize>(ms: &mut [Motion; M], delta: f64) {
    let (s, c) = crate::math::sincos(delta);
    for m in ms.iter_mut() {
        m.lin = turn_vec::<I, J>(&m.lin, -s, c);
        m.ang = turn_vec::<I, J>(&m.ang, -s, c);
    }
}

/// `⟨f, u⟩` for `f` of the form `Y S` (`Y` a [`SymInertia`]): the component
/// that form always has zero (linear along a revolute axis, angular along a
/// prismatic one) is skipped.
#[inline(always)]
fn axis_dot(jk: &JointKind, f: &Force, u: &Motion) -> f64 {
    match jk {
        JointKind::RevoluteX => dot_skip::<0, true>(f, u),
        JointKind::RevoluteY => dot_skip::<1, true>(f, u),
        JointKind::RevoluteZ => dot_skip::<2, true>(f, u),
        JointKind::PrismaticX => dot_skip::<0, false>(f, u),
        JointKind::PrismaticY => dot_skip::<1, false>(f, u),
        JointKind::PrismaticZ => dot_skip::<2, false>(f, u),
        _ => f.dot(u),
    }
}

/// `⟨f, u⟩` without component `K` of the linear (`LIN`) or angular part.
#[inline(always)]
fn dot_skip<const K: usize, const LIN: bool>(f: &Force, u: &Motion) -> f64 {
    let mut sum = 0.0;
    for c in 0..3 {
        if !LIN || c != K {
            sum += f.lin[c] * u.lin[c];
        }
    }
    for c in 0..3 {
        if LIN || c != K {
            sum += f.ang[c] * u.ang[c];
        }
    }
    sum
}

/// `⟨f, u × S⟩` for the unit motion `S` of `jk`, from the two components
/// `u × S` has for an axis-aligned kind (`u × e_K = u_J e_I − u_I e_J`).
#[inline(always)]
fn dot_cross_axis(jk: &JointKind, f: &Force, u: &Motion) -> f64 {
    match jk {
        JointKind::RevoluteX => dot_cross_rev::<1, 2>(f, u),
        JointKind::RevoluteY => dot_cross_rev::<2, 0>(f, u),
        JointKind::RevoluteZ => dot_cross_rev::<0, 1>(f, u),
        JointKind::PrismaticX => dot_cross_pri::<1, 2>(f, u),
        JointKind::PrismaticY => dot_cross_pri::<2, 0>(f, u),
        JointKind::PrismaticZ => dot_cross_pri::<0, 1>(f, u),
        _ => f.dot(&jk.cross_motion(u, 1.0)),
    }
}

/// [`dot_cross_axis`] for `S = [0; e_K]`, `(I, J, K)` cyclic.
#[inline(always)]
fn dot_cross_rev<const I: usize, const J: usize>(f: &Force, u: &Motion) -> f64 {
    f.lin[I] * u.lin[J] - f.lin[J] * u.lin[I] + (f.ang[I] * u.ang[J] - f.ang[J] * u.ang[I])
}

/// [`dot_cross_axis`] for `S = [e_K; 0]`: `u × S = [ω × e_K; 0]`.
#[inline(always)]
fn dot_cross_pri<const I: usize, const J: usize>(f: &Force, u: &Motion) -> f64 {
    f.lin[I] * u.ang[J] - f.lin[J] * u.ang[I]
}

/// `S ×* f` for the unit motion `S` of `jk` (`e_K × u = u_I e_J − u_J e_I`).
#[inline(always)]
fn axis_cross_force(jk: &JointKind, f: &Force) -> Force {
    match jk {
        JointKind::RevoluteX => Force::new(axis_cross::<1, 2>(&f.lin), axis_cross::<1, 2>(&f.ang)),
        JointKind::RevoluteY => Force::new(axis_cross::<2, 0>(&f.lin), axis_cross::<2, 0>(&f.ang)),
        JointKind::RevoluteZ => Force::new(axis_cross::<0, 1>(&f.lin), axis_cross::<0, 1>(&f.ang)),
        // Prismatic S = [e_K; 0]: S ×* f = [0; e_K × f_lin].
        JointKind::PrismaticX => Force::new(Vector3::zeros(), axis_cross::<1, 2>(&f.lin)),
        JointKind::PrismaticY => Force::new(Vector3::zeros(), axis_cross::<2, 0>(&f.lin)),
        JointKind::PrismaticZ => Force::new(Vector3::zeros(), axis_cross::<0, 1>(&f.lin)),
        _ => jk.motion(1.0).cross_force(f),
    }
}

/// `e_K × u = u_I e_J − u_J e_I`, `(I, J, K)` cyclic.
#[inline(always)]
fn axis_cross<const I: usize, const J: usize>(u: &Vector3<f64>) -> Vector3<f64> {
    let mut o = Vector3::zeros();
    o[I] = -u[J];
    o[J] = u[I];
    o
}
