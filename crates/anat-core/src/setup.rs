//! What a robot description says about the experiment run on it, carried by
//! the [`ModelOf`]: the joints locked into it and their positions, the rest
//! posture and the gains. A URDF gives them in its `<anat:experiment>` element
//! (docs/design.md, "The `anat:experiment` element"), the identified URDF of
//! `anat identify` writes them, and every front end takes them as its defaults
//! ([`crate::Gains::default_for`], [`crate::plan::default_rest`]), so a model
//! carries its experiment wherever it goes.

use crate::control::Gains;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::error::{check_finite, Error, Result};
use crate::model::{ModelOf, Name};
use nalgebra::DefaultAllocator;

/// Most locked joints a model records.
pub const MAX_LOCKED: usize = 32;

/// The experiment a model carries (see the module documentation).
#[derive(Clone, Debug, PartialEq)]
pub struct Setup<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Joints of the robot description folded into this model's bodies, with
    /// the position each was locked at \[rad or m\]: a plant URDF of the whole
    /// robot locks them too.
    pub locked: heapless::Vec<(Name, f64), MAX_LOCKED>,
    /// Rest posture of the experiment \[m, rad\], in model joint order.
    pub rest: Option<VecD<D>>,
    /// Gains Kp, Kd of the experiment.
    pub gains: Option<SetupGains<D>>,
}

impl<D: Dof> Default for Setup<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    fn default() -> Self {
        Self {
            locked: heapless::Vec::new(),
            rest: None,
            gains: None,
        }
    }
}

/// The gains a model carries, for any joint count ([`Gains`] is the control
/// loop's, fixed-size and validated the same way).
#[derive(Clone, Debug, PartialEq)]
pub struct SetupGains<D: Dof>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// Kp, one per joint.
    pub kp: VecD<D>,
    /// Kd, one per joint.
    pub kd: VecD<D>,
}

impl<const N: usize> From<Gains<N>> for SetupGains<nalgebra::Const<N>> {
    fn from(g: Gains<N>) -> Self {
        Self { kp: g.kp, kd: g.kd }
    }
}

fn check_gains(kp: &[f64], kd: &[f64]) -> Result<()> {
    for (what, g) in [("kp", kp), ("kd", kd)] {
        check_finite(what, g)?;
        if let Some(v) = g.iter().find(|v| **v <= 0.0) {
            return Err(Error::OutOfRange {
                what,
                value: *v,
                expected: "every gain > 0",
            });
        }
    }
    Ok(())
}

impl<D: Dof> ModelOf<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    /// The experiment this model carries.
    pub fn setup(&self) -> &Setup<D> {
        &self.setup
    }

    /// A copy carrying `setup`; its rest posture must be finite and inside
    /// the position limits, its locked positions finite.
    pub fn with_setup(&self, setup: Setup<D>) -> Result<Self> {
        for (_, p) in &setup.locked {
            check_finite("locked joint position", &[*p])?;
        }
        if let Some(r) = &setup.rest {
            check_finite("rest posture", r.as_slice())?;
            self.check_position_limits(r)?;
        }
        if let Some(g) = &setup.gains {
            self.check_len("kp", g.kp.len())?;
            self.check_len("kd", g.kd.len())?;
            check_gains(g.kp.as_slice(), g.kd.as_slice())?;
        }
        let mut m = self.clone();
        m.setup = setup;
        Ok(m)
    }

    /// The position a joint of the description was locked at, if it was.
    pub fn locked_position(&self, joint: &str) -> Option<f64> {
        self.setup
            .locked
            .iter()
            .find(|(n, _)| n.as_str() == joint)
            .map(|(_, p)| *p)
    }
}

/// Record `locks` as a setup's locked joints; more than [`MAX_LOCKED`] is an
/// error rather than a silently shorter list.
pub fn locked_list<'a>(
    locks: impl IntoIterator<Item = (&'a str, f64)>,
) -> Result<heapless::Vec<(Name, f64), MAX_LOCKED>> {
    let mut out = heapless::Vec::new();
    for (j, p) in locks {
        out.push((crate::model::name(j), p))
            .map_err(|_| Error::OutOfRange {
                what: "locked joints",
                value: (MAX_LOCKED + 1) as f64,
                expected: "at most 32 locked joints",
            })?;
    }
    Ok(out)
}
