//! The one registry of control laws: their names, how they parse, their
//! defaults and how each is built for a model of any DOF. Every front end —
//! `anat`, `anat sweep`, `anat run`, the Python bindings — builds its
//! controllers here, so a name or a default exists exactly once.

use super::{
    ComputedTorqueOf, ControlLaw, ControlOutputOf, GainsOf, HierarchicalOf, PdGravityOf, RobustOf,
    SlotineLiOf,
};
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::{Error, Result};
use crate::model::ModelOf;
use nalgebra::{Const, DefaultAllocator, U1};

/// Default natural frequency of the computed-torque baseline's critically
/// damped error dynamics \[rad/s\].
pub const DEFAULT_WN: f64 = 20.0;
/// Default switching gain of the robust term: this factor × the model's
/// Coulomb friction of each joint (a margin over the friction it rejects).
pub const DEFAULT_ROBUST_K_FACTOR: f64 = 1.5;
/// Default boundary layer of the robust term on revolute joints \[rad/s\].
pub const DEFAULT_ROBUST_PHI_REVOLUTE: f64 = 0.05;
/// Default boundary layer of the robust term on prismatic joints \[m/s\].
pub const DEFAULT_ROBUST_PHI_PRISMATIC: f64 = 0.002;

/// A control law, by the name every front end uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Law {
    /// The paper's hierarchical sliding-mode law, eq. (24), gains Kp, Kd.
    Hierarchical,
    /// Eq. (24) plus the robust reaching term k·sat(S/φ).
    HierarchicalRobust,
    /// PD + gravity compensation, gains Kp, Kd.
    PdGravity,
    /// Centralised computed torque, critically damped at ωn.
    ComputedTorque,
    /// Slotine-Li (non-adaptive), Λ = Kp/Kd, K_D = Kd.
    SlotineLi,
}

/// The names of every law, for messages.
const KNOWN: &str = "hierarchical, hierarchical_robust, pd_gravity, computed_torque, slotine_li";

impl Law {
    /// Every law, in table order.
    pub const ALL: [Law; 5] = [
        Law::Hierarchical,
        Law::HierarchicalRobust,
        Law::PdGravity,
        Law::ComputedTorque,
        Law::SlotineLi,
    ];

    /// Its name in tables, file names, the CLI and Python (`Controller::name`).
    pub const fn name(self) -> &'static str {
        match self {
            Law::Hierarchical => "hierarchical",
            Law::HierarchicalRobust => "hierarchical_robust",
            Law::PdGravity => "pd_gravity",
            Law::ComputedTorque => "computed_torque",
            Law::SlotineLi => "slotine_li",
        }
    }

    /// One line for `--help` and docstrings.
    pub const fn summary(self) -> &'static str {
        match self {
            Law::Hierarchical => {
                "the paper's hierarchical sliding-mode law, eq. (24), gains Kp, Kd"
            }
            Law::HierarchicalRobust => {
                "eq. (24) plus the reaching term k·sat(S/φ) (robust k and φ)"
            }
            Law::PdGravity => "PD + gravity compensation, gains Kp, Kd",
            Law::ComputedTorque => {
                "computed torque (feedback linearisation), critically damped at ωn"
            }
            Law::SlotineLi => "Slotine-Li passivity-based law (non-adaptive), Λ = Kp/Kd, K_D = Kd",
        }
    }

    /// The law called `name`, or [`Error::UnknownLaw`].
    pub fn from_name(name: &str) -> Result<Law> {
        Law::ALL
            .into_iter()
            .find(|l| l.name() == name)
            .ok_or_else(|| Error::UnknownLaw {
                name: crate::error::truncated(name),
                known: KNOWN,
            })
    }

    /// Whether the law uses the robust term's k and φ.
    pub const fn is_robust(self) -> bool {
        matches!(self, Law::HierarchicalRobust)
    }
}

impl core::fmt::Display for Law {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

impl core::str::FromStr for Law {
    type Err = Error;
    fn from_str(s: &str) -> Result<Law> {
        Law::from_name(s)
    }
}

impl<D: Dof> RobustOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// The default robust term on `model`: k = [`DEFAULT_ROBUST_K_FACTOR`] ×
    /// each joint's Coulomb friction, φ = [`DEFAULT_ROBUST_PHI_PRISMATIC`] or
    /// [`DEFAULT_ROBUST_PHI_REVOLUTE`] by joint type.
    pub fn default_for(model: &ModelOf<D>) -> Self {
        Self {
            k: model.coulomb() * DEFAULT_ROBUST_K_FACTOR,
            phi: VecD::<D>::from_fn_generic(model.dim(), U1, |i, _| {
                if model.joints()[i].is_revolute() {
                    DEFAULT_ROBUST_PHI_REVOLUTE
                } else {
                    DEFAULT_ROBUST_PHI_PRISMATIC
                }
            }),
        }
    }
}

impl<D: Dof> GainsOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Critically damped error dynamics at natural frequency `wn` \[rad/s\]
    /// on each of `dim` joints: Kp = ωn² \[1/s²\], Kd = 2ωn \[1/s\] (the
    /// computed-torque baseline's gains).
    pub fn critically_damped_in(dim: D, wn: f64) -> Result<Self> {
        Self::uniform(dim, wn * wn, 2.0 * wn)
    }

    /// The default gains of `model`: those it carries
    /// ([`crate::setup::Setup::gains`], e.g. from a URDF's `<anat:experiment>`),
    /// else the paper's for the 5-DOF ANAT (a model named `anat` with 5 active
    /// joints), else none.
    pub fn default_for(model: &ModelOf<D>) -> Option<Self> {
        if let Some(g) = &model.setup().gains {
            return Some(Self {
                kp: g.kp.clone(),
                kd: g.kd.clone(),
            });
        }
        if model.dof() != 5 || model.robot_name() != "anat" {
            return None;
        }
        let p = super::Gains::<5>::paper();
        Self::from_slices_in(model.dim(), p.kp.as_slice(), p.kd.as_slice()).ok()
    }
}

impl<const N: usize> super::Gains<N> {
    /// Critically damped error dynamics at natural frequency `wn` \[rad/s\]:
    /// Kp = ωn² \[1/s²\], Kd = 2ωn \[1/s\] (the computed-torque baseline's gains).
    pub fn critically_damped(wn: f64) -> Result<Self> {
        Self::critically_damped_in(Const::<N>, wn)
    }
}

/// Everything a law needs beyond its model, with every default in one place,
/// for `D` joints.
#[derive(Clone, Debug, PartialEq)]
pub struct LawParamsOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Kp, Kd of hierarchical, hierarchical_robust, pd_gravity and slotine_li
    /// \[N/m, N·s/m on prismatic joints; N·m/rad, N·m·s/rad on revolute\].
    pub gains: GainsOf<D>,
    /// The robust term of hierarchical_robust.
    pub robust: RobustOf<D>,
    /// The computed-torque baseline's error-dynamics gains \[1/s², 1/s\].
    pub computed_torque: GainsOf<D>,
}

/// [`LawParamsOf`] for `N` joints fixed at compile time.
pub type LawParams<const N: usize> = LawParamsOf<Const<N>>;

impl<const N: usize> Copy for LawParamsOf<Const<N>> {}

impl<D: Dof> LawParamsOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// `gains` with the defaults of everything else on `model`: the robust term
    /// of [`RobustOf::default_for`], computed torque at [`DEFAULT_WN`].
    pub fn new(model: &ModelOf<D>, gains: GainsOf<D>) -> Result<Self> {
        gains.check_dof(model.dof())?;
        Ok(Self {
            gains,
            robust: RobustOf::default_for(model),
            computed_torque: GainsOf::critically_damped_in(model.dim(), DEFAULT_WN)?,
        })
    }

    /// All defaults, where `model` has default gains ([`GainsOf::default_for`]).
    pub fn defaults(model: &ModelOf<D>) -> Option<Self> {
        GainsOf::default_for(model).and_then(|g| Self::new(model, g).ok())
    }

    /// The computed-torque baseline critically damped at `wn` \[rad/s\].
    pub fn with_wn(mut self, wn: f64) -> Result<Self> {
        if !(wn.is_finite() && wn > 0.0) {
            return Err(Error::OutOfRange {
                what: "wn",
                value: wn,
                expected: "a natural frequency > 0 rad/s",
            });
        }
        let dim = self.computed_torque.kp.shape_generic().0;
        self.computed_torque = GainsOf::critically_damped_in(dim, wn)?;
        Ok(self)
    }
}

/// Any law of the registry, built for `D` joints: one type the front ends
/// hold without boxing (so it also serves `no_std` users).
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum AnyControllerOf<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// `hierarchical` or `hierarchical_robust`.
    Hierarchical(HierarchicalOf<D>),
    /// `pd_gravity`.
    PdGravity(PdGravityOf<D>),
    /// `computed_torque`.
    ComputedTorque(ComputedTorqueOf<D>),
    /// `slotine_li`.
    SlotineLi(SlotineLiOf<D>),
}

/// [`AnyControllerOf`] for `N` joints fixed at compile time.
pub type AnyController<const N: usize> = AnyControllerOf<Const<N>>;

/// Build `law` on `model` with `params` (the robust term is checked here).
pub fn build<D: Dof>(
    law: Law,
    model: &ModelOf<D>,
    params: &LawParamsOf<D>,
) -> Result<AnyControllerOf<D>>
where
    DefaultAllocator: DofAlloc<D>,
{
    let n = model.dof();
    params.gains.check_dof(n)?;
    params.computed_torque.check_dof(n)?;
    let gains = || params.gains.clone();
    Ok(match law {
        Law::Hierarchical => AnyControllerOf::Hierarchical(HierarchicalOf::new(model, gains())),
        Law::HierarchicalRobust => AnyControllerOf::Hierarchical(
            HierarchicalOf::new(model, gains()).with_robust(params.robust.clone())?,
        ),
        Law::PdGravity => AnyControllerOf::PdGravity(PdGravityOf::new(model, gains())),
        Law::ComputedTorque => AnyControllerOf::ComputedTorque(ComputedTorqueOf::new(
            model,
            params.computed_torque.clone(),
        )),
        Law::SlotineLi => AnyControllerOf::SlotineLi(SlotineLiOf::new(model, gains())),
    })
}

impl<D: Dof> AnyControllerOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// The law it implements.
    pub fn law(&self) -> Law {
        match self {
            AnyControllerOf::Hierarchical(h) if h.robust().is_some() => Law::HierarchicalRobust,
            AnyControllerOf::Hierarchical(_) => Law::Hierarchical,
            AnyControllerOf::PdGravity(_) => Law::PdGravity,
            AnyControllerOf::ComputedTorque(_) => Law::ComputedTorque,
            AnyControllerOf::SlotineLi(_) => Law::SlotineLi,
        }
    }
}

impl<D: Dof> ControlLaw<D> for AnyControllerOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn name(&self) -> &'static str {
        self.law().name()
    }

    fn dof(&self) -> usize {
        match self {
            AnyControllerOf::Hierarchical(c) => c.dof(),
            AnyControllerOf::PdGravity(c) => c.dof(),
            AnyControllerOf::ComputedTorque(c) => c.dof(),
            AnyControllerOf::SlotineLi(c) => c.dof(),
        }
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
        match self {
            AnyControllerOf::Hierarchical(c) => c.update_into(q, v, q_d, v_d, a_d, out),
            AnyControllerOf::PdGravity(c) => c.update_into(q, v, q_d, v_d, a_d, out),
            AnyControllerOf::ComputedTorque(c) => c.update_into(q, v, q_d, v_d, a_d, out),
            AnyControllerOf::SlotineLi(c) => c.update_into(q, v, q_d, v_d, a_d, out),
        }
    }
}
