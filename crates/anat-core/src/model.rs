//! The immutable robot model.

use crate::error::{Error, Result};
use crate::joint::JointKind;
use crate::spatial::{Inertia, Se3};
use nalgebra::{SVector, Vector3};

/// Longest joint or link name kept in a model.
pub const NAME_LEN: usize = 64;
/// A fixed-capacity name (no allocation).
pub type Name = heapless::String<NAME_LEN>;
/// Largest DOF the dynamic dispatch helpers ([`crate::with_dof!`]) cover.
pub const MAX_DOF: usize = 12;
/// Parent index of a body attached to the base.
pub const BASE: usize = usize::MAX;

/// Joint limits and friction of one active joint, SI units.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit \[rad or m\] (−∞ when unbounded).
    pub lower: f64,
    /// Upper position limit \[rad or m\] (+∞ when unbounded).
    pub upper: f64,
    /// Velocity limit \[rad/s or m/s\] (+∞ when unknown).
    pub velocity: f64,
    /// Effort limit \[N·m or N\] (+∞ when unknown).
    pub effort: f64,
}

impl Default for JointLimits {
    fn default() -> Self {
        Self {
            lower: f64::NEG_INFINITY,
            upper: f64::INFINITY,
            velocity: f64::INFINITY,
            effort: f64::INFINITY,
        }
    }
}

/// Description of one moving body and the joint that carries it, used to build a
/// [`Model`] without a URDF (and by the URDF loader after it folds fixed joints).
#[derive(Clone, Debug, PartialEq)]
pub struct BodySpec {
    /// Joint name.
    pub name: Name,
    /// Parent body index (must be smaller than this body's index), or [`BASE`].
    pub parent: usize,
    /// Joint kind and axis.
    pub joint: JointKind,
    /// Pose of the joint frame in the parent body frame at q = 0.
    pub placement: Se3,
    /// Inertia of the body (all fixed children already merged), body frame.
    pub inertia: Inertia,
    /// Limits.
    pub limits: JointLimits,
    /// Viscous friction coefficient `F` of eq. (1) \[N·m·s/rad or N·s/m\].
    pub damping: f64,
    /// Coulomb friction \[N·m or N\].
    pub coulomb: f64,
}

/// The tool frame the kinematics report.
#[derive(Clone, Debug, PartialEq)]
pub struct TipSpec {
    /// Link name.
    pub name: Name,
    /// Body carrying the tip, or [`BASE`].
    pub body: usize,
    /// Pose of the tip frame in that body's frame.
    pub placement: Se3,
}

/// An immutable rigid-body tree with `N` one-DOF joints (Pinocchio's `Model`).
///
/// Bodies are in depth-first order: a body's parent comes before it and every
/// subtree is a contiguous index range, which the recursions and the hierarchical
/// law rely on.
#[derive(Clone, Debug)]
pub struct Model<const N: usize> {
    pub(crate) parents: [usize; N],
    pub(crate) joints: [JointKind; N],
    pub(crate) placements: [Se3; N],
    pub(crate) inertias: [Inertia; N],
    /// Every body inertia given in principal axes (off-diagonals exactly 0):
    /// CRBA rotates those with a third of the products. Scaling keeps it.
    pub(crate) principal_inertias: bool,
    pub(crate) limits: [JointLimits; N],
    pub(crate) damping: SVector<f64, N>,
    pub(crate) coulomb: SVector<f64, N>,
    pub(crate) armature: SVector<f64, N>,
    pub(crate) names: [Name; N],
    pub(crate) subtree_end: [usize; N],
    pub(crate) supports_tip: [bool; N],
    pub(crate) gravity: Vector3<f64>,
    pub(crate) tip: TipSpec,
    pub(crate) robot_name: Name,
    /// The experiment it carries (locked joints, rest posture, gains).
    pub(crate) setup: crate::setup::Setup<N>,
}

/// Standard gravity along −z \[m/s²\].
pub const DEFAULT_GRAVITY: [f64; 3] = [0.0, 0.0, -9.81];

impl<const N: usize> Model<N> {
    /// Build and validate a model from body descriptions.
    ///
    /// Bodies must be given parents-first (each parent index smaller than the
    /// child's) and depth-first (each subtree contiguous). Masses must be
    /// non-negative, inertias symmetric positive semi-definite, axes unit, all
    /// numbers finite.
    pub fn from_bodies(
        robot_name: &str,
        bodies: &[BodySpec],
        tip: TipSpec,
        gravity: [f64; 3],
    ) -> Result<Self> {
        if bodies.len() != N {
            return Err(Error::DofMismatch {
                expected: N,
                got: bodies.len(),
            });
        }
        for (i, b) in bodies.iter().enumerate() {
            validate_body(i, b)?;
        }
        crate::error::check_finite("gravity", &gravity)?;
        if tip.body != BASE && tip.body >= N {
            return Err(Error::InvalidBody {
                body: tip.body,
                reason: "tip body index out of range",
                value: tip.body as f64,
            });
        }
        let mut subtree_end: [usize; N] = core::array::from_fn(|i| i + 1);
        for j in (0..N).rev() {
            let p = bodies[j].parent;
            if p != BASE {
                subtree_end[p] = subtree_end[p].max(subtree_end[j]);
            }
        }
        // Depth-first check: every body in [i+1, end) descends from i.
        for i in 0..N {
            for j in i + 1..subtree_end[i] {
                let mut k = bodies[j].parent;
                while k != BASE && k > i {
                    k = bodies[k].parent;
                }
                if k != i {
                    return Err(Error::InvalidBody {
                        body: j,
                        reason: "bodies are not in depth-first order",
                        value: bodies[j].parent as f64,
                    });
                }
            }
        }
        let mut supports_tip = [false; N];
        let mut k = tip.body;
        while k != BASE {
            supports_tip[k] = true;
            k = bodies[k].parent;
        }
        Ok(Self {
            parents: core::array::from_fn(|i| bodies[i].parent),
            joints: core::array::from_fn(|i| bodies[i].joint),
            placements: core::array::from_fn(|i| bodies[i].placement),
            inertias: core::array::from_fn(|i| bodies[i].inertia),
            principal_inertias: bodies.iter().all(|b| {
                let i = &b.inertia.rot_inertia;
                i[(0, 1)] == 0.0 && i[(0, 2)] == 0.0 && i[(1, 2)] == 0.0
            }),
            limits: core::array::from_fn(|i| bodies[i].limits),
            damping: SVector::from_fn(|i, _| bodies[i].damping),
            coulomb: SVector::from_fn(|i, _| bodies[i].coulomb),
            armature: SVector::zeros(),
            names: core::array::from_fn(|i| bodies[i].name.clone()),
            subtree_end,
            supports_tip,
            gravity: Vector3::from(gravity),
            tip,
            robot_name: Name::try_from(truncate(robot_name)).unwrap_or_default(),
            setup: crate::setup::Setup::default(),
        })
    }

    /// Number of active joints.
    pub const DOF: usize = N;

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        N
    }
    /// Robot name from the URDF.
    pub fn robot_name(&self) -> &str {
        &self.robot_name
    }
    /// Active joint names, in model order.
    pub fn joint_names(&self) -> &[Name; N] {
        &self.names
    }
    /// Index of the named joint.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n.as_str() == name)
    }
    /// Parent body of every body ([`BASE`] for bodies on the base).
    pub fn parents(&self) -> &[usize; N] {
        &self.parents
    }
    /// Joint kinds.
    pub fn joints(&self) -> &[JointKind; N] {
        &self.joints
    }
    /// Joint placements in their parent body at q = 0.
    pub fn placements(&self) -> &[Se3; N] {
        &self.placements
    }
    /// Body inertias (fixed children merged).
    pub fn inertias(&self) -> &[Inertia; N] {
        &self.inertias
    }
    /// Joint limits.
    pub fn limits(&self) -> &[JointLimits; N] {
        &self.limits
    }
    /// Viscous friction coefficients `F` (eq. 1).
    pub fn damping(&self) -> &SVector<f64, N> {
        &self.damping
    }
    /// Coulomb friction levels.
    pub fn coulomb(&self) -> &SVector<f64, N> {
        &self.coulomb
    }
    /// Reflected rotor inertia of each joint's drive, `N_gear² J_rotor`
    /// [kg·m² or kg]: added to the diagonal of `B(q)` (Pinocchio's and MuJoCo's
    /// `armature`). URDF cannot express it; see [`Model::with_armature`].
    pub fn armature(&self) -> &SVector<f64, N> {
        &self.armature
    }
    /// A copy with the given armature (each ≥ 0, finite).
    pub fn with_armature(&self, armature: SVector<f64, N>) -> Result<Self> {
        crate::error::check_finite("armature", armature.as_slice())?;
        if let Some(a) = armature.iter().find(|a| **a < 0.0) {
            return Err(Error::OutOfRange {
                what: "armature",
                value: *a,
                expected: ">= 0",
            });
        }
        let mut m = self.clone();
        m.armature = armature;
        Ok(m)
    }
    /// A copy with the given viscous (`damping`) and Coulomb friction of each
    /// joint (each ≥ 0, finite).
    pub fn with_friction(
        &self,
        damping: SVector<f64, N>,
        coulomb: SVector<f64, N>,
    ) -> Result<Self> {
        for (what, f) in [("damping", &damping), ("coulomb", &coulomb)] {
            crate::error::check_finite(what, f.as_slice())?;
            if let Some(x) = f.iter().find(|x| **x < 0.0) {
                return Err(Error::OutOfRange {
                    what,
                    value: *x,
                    expected: ">= 0",
                });
            }
        }
        let mut m = self.clone();
        m.damping = damping;
        m.coulomb = coulomb;
        Ok(m)
    }
    /// Gravity in the base frame \[m/s²\].
    pub fn gravity(&self) -> &Vector3<f64> {
        &self.gravity
    }
    /// The tip frame.
    pub fn tip(&self) -> &TipSpec {
        &self.tip
    }
    /// One past the last body of the subtree rooted at `i`.
    pub fn subtree_end(&self, i: usize) -> usize {
        self.subtree_end[i]
    }
    /// Whether joint `i` moves the tip.
    pub fn supports_tip(&self, i: usize) -> bool {
        self.supports_tip[i]
    }
    /// Total mass of the moving bodies \[kg\].
    pub fn total_mass(&self) -> f64 {
        self.inertias.iter().map(|y| y.mass).sum()
    }

    /// A copy with a different gravity vector (e.g. another mounting).
    pub fn with_gravity(&self, gravity: [f64; 3]) -> Result<Self> {
        crate::error::check_finite("gravity", &gravity)?;
        let mut m = self.clone();
        m.gravity = Vector3::from(gravity);
        Ok(m)
    }

    /// A copy whose body masses and inertias are scaled by `1 + scale[i]`
    /// (model mismatch studies: the plant heavier than the controller's model).
    pub fn with_scaled_inertia(&self, scale: &SVector<f64, N>) -> Result<Self> {
        crate::error::check_finite("scale", scale.as_slice())?;
        let mut m = self.clone();
        for (i, y) in m.inertias.iter_mut().enumerate() {
            let s = 1.0 + scale[i];
            if s < 0.0 {
                return Err(Error::OutOfRange {
                    what: "inertia scale",
                    value: scale[i],
                    expected: "> -1",
                });
            }
            y.mass *= s;
            y.rot_inertia *= s;
        }
        Ok(m)
    }

    /// A copy with the limits replaced.
    pub fn with_limits(&self, limits: [JointLimits; N]) -> Self {
        let mut m = self.clone();
        m.limits = limits;
        m
    }

    /// Check a configuration against the position limits.
    pub fn check_position_limits(&self, q: &SVector<f64, N>) -> Result<()> {
        for i in 0..N {
            let l = &self.limits[i];
            if q[i] < l.lower || q[i] > l.upper {
                return Err(Error::PositionOutOfLimits {
                    joint: i + 1,
                    value: q[i],
                    lower: l.lower,
                    upper: l.upper,
                    unit: self.joints[i].position_unit(),
                });
            }
        }
        Ok(())
    }
}

fn truncate(s: &str) -> &str {
    let mut end = s.len().min(NAME_LEN);
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    &s[..end]
}

/// Make a [`Name`] from a string, truncated to [`NAME_LEN`] bytes.
pub fn name(s: &str) -> Name {
    Name::try_from(truncate(s)).unwrap_or_default()
}

pub(crate) fn validate_body(i: usize, b: &BodySpec) -> Result<()> {
    let bad = |reason: &'static str, value: f64| Error::InvalidBody {
        body: i,
        reason,
        value,
    };
    if b.parent != BASE && b.parent >= i {
        return Err(bad(
            "parent must come before the body (parents-first order)",
            b.parent as f64,
        ));
    }
    let axis = b.joint.axis();
    if axis.iter().any(|x| !x.is_finite()) || (axis.norm() - 1.0).abs() > 1e-9 {
        return Err(bad("joint axis is not a unit vector", axis.norm()));
    }
    let p = &b.placement;
    if p.rot.iter().chain(p.trans.iter()).any(|x| !x.is_finite()) {
        return Err(bad("placement is not finite", f64::NAN));
    }
    let orth = (p.rot.transpose() * p.rot - nalgebra::Matrix3::identity()).norm();
    if orth > 1e-9 {
        return Err(bad("placement rotation is not orthonormal", orth));
    }
    let y = &b.inertia;
    if !y.mass.is_finite() || y.mass < 0.0 {
        return Err(bad("mass must be finite and non-negative", y.mass));
    }
    if y.com
        .iter()
        .chain(y.rot_inertia.iter())
        .any(|x| !x.is_finite())
    {
        return Err(bad("inertia is not finite", f64::NAN));
    }
    let asym = (y.rot_inertia - y.rot_inertia.transpose()).norm();
    if asym > 1e-12 * (1.0 + y.rot_inertia.norm()) {
        return Err(bad("inertia tensor is not symmetric", asym));
    }
    let eig = y.rot_inertia.symmetric_eigenvalues();
    let min = eig.iter().cloned().fold(f64::INFINITY, f64::min);
    if min < -1e-12 * (1.0 + y.rot_inertia.norm()) {
        return Err(bad("inertia tensor is not positive semi-definite", min));
    }
    // Principal moments must satisfy the triangle inequality to be physical.
    let sum: f64 = eig.iter().sum();
    for e in eig.iter() {
        if *e > sum - *e + 1e-9 * (1.0 + sum) {
            return Err(bad("inertia violates the triangle inequality", *e));
        }
    }
    let l = &b.limits;
    if l.lower.is_nan() || l.upper.is_nan() || l.lower > l.upper {
        return Err(bad("joint limits: lower > upper", l.lower));
    }
    if l.velocity.is_nan() || l.velocity < 0.0 || l.effort.is_nan() || l.effort < 0.0 {
        return Err(bad(
            "velocity and effort limits must be >= 0",
            l.velocity.min(l.effort),
        ));
    }
    if !b.damping.is_finite() || b.damping < 0.0 {
        return Err(bad("damping must be finite and >= 0", b.damping));
    }
    if !b.coulomb.is_finite() || b.coulomb < 0.0 {
        return Err(bad("Coulomb friction must be finite and >= 0", b.coulomb));
    }
    Ok(())
}
