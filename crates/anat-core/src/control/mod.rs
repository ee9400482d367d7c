//! Joint-space controllers behind one trait: the paper's hierarchical
//! sliding-mode law (eq. 24) and the baselines it is compared with.
//!
//! Every law is written once, generic over the joint count [`Dof`]
//! (`Const<N>` or `Dyn`), and implements [`ControlLaw`], whose
//! [`ControlLaw::update_into`] writes into a caller-owned [`ControlOutputOf`]
//! and never allocates. For `Const<N>` the same laws also implement
//! [`Controller<N>`], which returns its output by value.

mod computed_torque;
mod hierarchical;
mod pd_gravity;
pub mod registry;
mod slotine_li;

pub use computed_torque::{ComputedTorque, ComputedTorqueOf};
pub use hierarchical::{Evaluation, Hierarchical, HierarchicalOf, Robust, RobustOf};
pub use pd_gravity::{PdGravity, PdGravityOf};
pub use registry::{build, AnyController, AnyControllerOf, Law, LawParams, LawParamsOf};
pub use slotine_li::{SlotineLi, SlotineLiOf};

use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::{check_finite, Error, Result};
use nalgebra::{Const, DefaultAllocator, SVector, U1};

/// Per-joint gains `Kp`, `Kd` (SI: N·m/rad, N·m·s/rad; N/m, N·s/m for prismatic),
/// for `D` joints ([`Gains<N>`] for a compile-time count).
#[derive(Clone, Debug, PartialEq)]
pub struct GainsOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Proportional gains.
    pub kp: VecD<D>,
    /// Derivative gains.
    pub kd: VecD<D>,
}

/// Gains of `N` joints fixed at compile time.
pub type Gains<const N: usize> = GainsOf<Const<N>>;

impl<const N: usize> Copy for GainsOf<Const<N>> {}

impl<D: Dof> GainsOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Validated gains: all finite and strictly positive (γ = Kp/Kd must exist),
    /// `kp` and `kd` of one length.
    pub fn new(kp: VecD<D>, kd: VecD<D>) -> Result<Self> {
        crate::error::check_len("kd", kd.as_slice(), kp.len())?;
        for (what, g) in [("kp", &kp), ("kd", &kd)] {
            check_finite(what, g.as_slice())?;
            if let Some(v) = g.iter().find(|v| **v <= 0.0) {
                return Err(Error::OutOfRange {
                    what,
                    value: *v,
                    expected: "every gain > 0",
                });
            }
        }
        Ok(Self { kp, kd })
    }

    /// From slices of `dim` elements each (checked lengths).
    pub fn from_slices_in(dim: D, kp: &[f64], kd: &[f64]) -> Result<Self> {
        crate::error::check_len("kp", kp, dim.value())?;
        crate::error::check_len("kd", kd, dim.value())?;
        Self::new(
            VecD::<D>::from_column_slice_generic(dim, U1, kp),
            VecD::<D>::from_column_slice_generic(dim, U1, kd),
        )
    }

    /// The same gain `kp`, `kd` on each of `dim` joints.
    pub fn uniform(dim: D, kp: f64, kd: f64) -> Result<Self> {
        Self::new(
            VecD::<D>::from_element_generic(dim, U1, kp),
            VecD::<D>::from_element_generic(dim, U1, kd),
        )
    }

    /// Both vectors have `n` elements, else [`Error::DimensionMismatch`].
    pub(crate) fn check_dof(&self, n: usize) -> Result<()> {
        crate::error::check_len("kp", self.kp.as_slice(), n)?;
        crate::error::check_len("kd", self.kd.as_slice(), n)
    }

    /// Number of joints.
    pub fn dof(&self) -> usize {
        self.kp.len()
    }

    /// `γ_i = Kp_i / Kd_i` (NaN past the end of a shorter `kd`, which the
    /// laws refuse at their update).
    pub fn gamma(&self) -> VecD<D> {
        let (kp, kd) = (&self.kp, &self.kd);
        VecD::<D>::from_fn_generic(kp.shape_generic().0, U1, |i, _| {
            kp[i] / kd.get(i).copied().unwrap_or(f64::NAN)
        })
    }
}

impl<const N: usize> Gains<N> {
    /// From slices (checked lengths).
    pub fn from_slices(kp: &[f64], kd: &[f64]) -> Result<Self> {
        Self::from_slices_in(Const::<N>, kp, kd)
    }
}

impl Gains<5> {
    /// The paper's gains for joints 1–5: Kp = \[100, 35, 20, 25, 20\],
    /// Kd = \[100, 1.85, 2, 4, 4\].
    pub fn paper() -> Self {
        Self {
            kp: SVector::from([100.0, 35.0, 20.0, 25.0, 20.0]),
            kd: SVector::from([100.0, 1.85, 2.0, 4.0, 4.0]),
        }
    }
}

/// What a controller computed, term by term, so users can plot each share.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlOutputOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Total torque command τ.
    pub tau: VecD<D>,
    /// Model-based ("equivalent") part.
    pub equivalent: VecD<D>,
    /// Feedback / switching part (Kd S, plus the robust reaching term).
    pub switching: VecD<D>,
    /// Sliding variables `S_i = q̃̇_i + γ_i q̃_i` (eq. 12).
    pub sliding: VecD<D>,
}

/// The output of a controller of `N` joints fixed at compile time.
pub type ControlOutput<const N: usize> = ControlOutputOf<Const<N>>;

impl<const N: usize> Copy for ControlOutputOf<Const<N>> {}

impl<D: Dof> ControlOutputOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// All zero, for `dim` joints: the buffer [`ControlLaw::update_into`] fills
    /// (allocate it once, outside the control loop).
    pub fn zeros(dim: D) -> Self {
        let z = || VecD::<D>::zeros_generic(dim, U1);
        Self {
            tau: z(),
            equivalent: z(),
            switching: z(),
            sliding: z(),
        }
    }
}

/// A joint-space tracking controller of `D` joints (`Const<N>` or `Dyn`).
/// `update_into` never allocates.
pub trait ControlLaw<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Short name (`hierarchical`, `pd_gravity`, …).
    fn name(&self) -> &'static str;
    /// Number of joints it controls.
    fn dof(&self) -> usize;
    /// The torque for measured `(q, v)` and desired `(q_d, v_d, a_d)`, written
    /// to `out`. Non-finite inputs are rejected with [`Error::NonFinite`],
    /// vectors (or `out`) of another length than [`ControlLaw::dof`] with
    /// [`Error::DimensionMismatch`]; `out` is then unspecified.
    #[allow(clippy::too_many_arguments)]
    fn update_into(
        &mut self,
        q: &VecD<D>,
        v: &VecD<D>,
        q_d: &VecD<D>,
        v_d: &VecD<D>,
        a_d: &VecD<D>,
        out: &mut ControlOutputOf<D>,
    ) -> Result<()>;
}

/// A joint-space tracking controller of `N` joints fixed at compile time,
/// returning its output by value. Every [`ControlLaw<Const<N>>`] is one.
/// `update` never allocates.
pub trait Controller<const N: usize> {
    /// Short name (`hierarchical`, `pd_gravity`, …).
    fn name(&self) -> &'static str;
    /// The torque for measured `(q, v)` and desired `(q_d, v_d, a_d)`.
    /// Non-finite inputs are rejected with [`Error::NonFinite`].
    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<ControlOutput<N>>;
}

impl<const N: usize, T: ControlLaw<Const<N>>> Controller<N> for T {
    #[inline]
    fn name(&self) -> &'static str {
        ControlLaw::name(self)
    }

    #[inline]
    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<ControlOutput<N>> {
        let mut out = ControlOutput::zeros(Const::<N>);
        self.update_into(q, v, q_d, v_d, a_d, &mut out)?;
        Ok(out)
    }
}

/// Finite inputs and outputs of `n` elements.
pub(crate) fn check_inputs<D: Dof>(
    n: usize,
    q: &VecD<D>,
    v: &VecD<D>,
    q_d: &VecD<D>,
    v_d: &VecD<D>,
    a_d: &VecD<D>,
    out: &ControlOutputOf<D>,
) -> Result<()>
where
    DefaultAllocator: DofAlloc<D>,
{
    for (what, x) in [("q", q), ("v", v), ("q_d", q_d), ("v_d", v_d), ("a_d", a_d)] {
        crate::error::check_len(what, x.as_slice(), n)?;
        check_finite(what, x.as_slice())?;
    }
    for (what, x) in [
        ("output tau", &out.tau),
        ("output equivalent", &out.equivalent),
        ("output switching", &out.switching),
        ("output sliding", &out.sliding),
    ] {
        crate::error::check_len(what, x.as_slice(), n)?;
    }
    Ok(())
}
