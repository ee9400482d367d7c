//! The one registry of control laws: their names, how they parse, their
//! defaults and how each is built for a model of any DOF. Every front end —
//! `anat`, `anat sweep`, `anat run`, the Python bindings — builds its
//! controllers here, so a name or a default exists exactly once.

use super::{
    ComputedTorque, ControlOutput, Controller, Gains, Hierarchical, PdGravity, Robust, SlotineLi,
};
use crate::error::{Error, Result};
use crate::model::Model;
use nalgebra::SVector;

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

impl<const N: usize> Robust<N> {
    /// The default robust term on `model`: k = [`DEFAULT_ROBUST_K_FACTOR`] ×
    /// each joint's Coulomb friction, φ = [`DEFAULT_ROBUST_PHI_PRISMATIC`] or
    /// [`DEFAULT_ROBUST_PHI_REVOLUTE`] by joint type.
    pub fn default_for(model: &Model<N>) -> Self {
        Self {
            k: *model.coulomb() * DEFAULT_ROBUST_K_FACTOR,
            phi: SVector::from_fn(|i, _| {
                if model.joints()[i].is_revolute() {
                    DEFAULT_ROBUST_PHI_REVOLUTE
                } else {
                    DEFAULT_ROBUST_PHI_PRISMATIC
                }
            }),
        }
    }
}

impl<const N: usize> Gains<N> {
    /// Critically damped error dynamics at natural frequency `wn` \[rad/s\]:
    /// Kp = ωn² \[1/s²\], Kd = 2ωn \[1/s\] (the computed-torque baseline's gains).
    pub fn critically_damped(wn: f64) -> Result<Self> {
        Self::new(SVector::repeat(wn * wn), SVector::repeat(2.0 * wn))
    }

    /// The default gains of `model`: those it carries
    /// ([`crate::setup::Setup::gains`], e.g. from a URDF's `<anat:experiment>`),
    /// else the paper's for the 5-DOF ANAT (a model named `anat` with 5 active
    /// joints), else none.
    pub fn default_for(model: &Model<N>) -> Option<Self> {
        if let Some(g) = &model.setup().gains {
            return Some(Self { kp: g.kp, kd: g.kd });
        }
        if N != 5 || model.robot_name() != "anat" {
            return None;
        }
        let p = Gains::<5>::paper();
        Some(Self {
            kp: SVector::from_column_slice(p.kp.as_slice()),
            kd: SVector::from_column_slice(p.kd.as_slice()),
        })
    }
}

/// Everything a law needs beyond its model, with every default in one place.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LawParams<const N: usize> {
    /// Kp, Kd of hierarchical, hierarchical_robust, pd_gravity and slotine_li
    /// \[N/m, N·s/m on prismatic joints; N·m/rad, N·m·s/rad on revolute\].
    pub gains: Gains<N>,
    /// The robust term of hierarchical_robust.
    pub robust: Robust<N>,
    /// The computed-torque baseline's error-dynamics gains \[1/s², 1/s\].
    pub computed_torque: Gains<N>,
}

impl<const N: usize> LawParams<N> {
    /// `gains` with the defaults of everything else on `model`: the robust term
    /// of [`Robust::default_for`], computed torque at [`DEFAULT_WN`].
    pub fn new(model: &Model<N>, gains: Gains<N>) -> Result<Self> {
        Ok(Self {
            gains,
            robust: Robust::default_for(model),
            computed_torque: Gains::critically_damped(DEFAULT_WN)?,
        })
    }

    /// All defaults, where `model` has default gains ([`Gains::default_for`]).
    pub fn defaults(model: &Model<N>) -> Option<Self> {
        Gains::default_for(model).and_then(|g| Self::new(model, g).ok())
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
        self.computed_torque = Gains::critically_damped(wn)?;
        Ok(self)
    }
}

/// Any law of the registry, built for `N` joints: one type the front ends
/// hold without boxing (so it also serves `no_std` users).
#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)]
pub enum AnyController<const N: usize> {
    /// `hierarchical` or `hierarchical_robust`.
    Hierarchical(Hierarchical<N>),
    /// `pd_gravity`.
    PdGravity(PdGravity<N>),
    /// `computed_torque`.
    ComputedTorque(ComputedTorque<N>),
    /// `slotine_li`.
    SlotineLi(SlotineLi<N>),
}

/// Build `law` on `model` with `params` (the robust term is checked here).
pub fn build<const N: usize>(
    law: Law,
    model: &Model<N>,
    params: &LawParams<N>,
) -> Result<AnyController<N>> {
    Ok(match law {
        Law::Hierarchical => AnyController::Hierarchical(Hierarchical::new(model, params.gains)),
        Law::HierarchicalRobust => AnyController::Hierarchical(
            Hierarchical::new(model, params.gains).with_robust(params.robust)?,
        ),
        Law::PdGravity => AnyController::PdGravity(PdGravity::new(model, params.gains)),
        Law::ComputedTorque => {
            AnyController::ComputedTorque(ComputedTorque::new(model, params.computed_torque))
        }
        Law::SlotineLi => AnyController::SlotineLi(SlotineLi::new(model, params.gains)),
    })
}

impl<const N: usize> AnyController<N> {
    /// The law it implements.
    pub fn law(&self) -> Law {
        match self {
            AnyController::Hierarchical(h) if h.robust().is_some() => Law::HierarchicalRobust,
            AnyController::Hierarchical(_) => Law::Hierarchical,
            AnyController::PdGravity(_) => Law::PdGravity,
            AnyController::ComputedTorque(_) => Law::ComputedTorque,
            AnyController::SlotineLi(_) => Law::SlotineLi,
        }
    }
}

impl<const N: usize> Controller<N> for AnyController<N> {
    fn name(&self) -> &'static str {
        self.law().name()
    }

    fn update(
        &mut self,
        q: &SVector<f64, N>,
        v: &SVector<f64, N>,
        q_d: &SVector<f64, N>,
        v_d: &SVector<f64, N>,
        a_d: &SVector<f64, N>,
    ) -> Result<ControlOutput<N>> {
        match self {
            AnyController::Hierarchical(c) => c.update(q, v, q_d, v_d, a_d),
            AnyController::PdGravity(c) => c.update(q, v, q_d, v_d, a_d),
            AnyController::ComputedTorque(c) => c.update(q, v, q_d, v_d, a_d),
            AnyController::SlotineLi(c) => c.update(q, v, q_d, v_d, a_d),
        }
    }
}
