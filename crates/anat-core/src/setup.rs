//! What a robot description says about the experiment run on it, carried by
//! the [`Model`]: the joints locked into it and their positions, the rest
//! posture and the gains. A URDF gives them in its `<anat:experiment>` element
//! (docs/design.md, "The `anat:experiment` element"), the identified URDF of
//! `anat identify` writes them, and every front end takes them as its defaults
//! ([`crate::Gains::default_for`], [`crate::plan::default_rest`]), so a model
//! carries its experiment wherever it goes.

use crate::control::Gains;
use crate::error::{check_finite, Error, Result};
use crate::model::{Model, Name};
use nalgebra::SVector;

/// Most locked joints a model records.
pub const MAX_LOCKED: usize = 32;

/// The experiment a model carries (see the module documentation).
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Setup<const N: usize> {
    /// Joints of the robot description folded into this model's bodies, with
    /// the position each was locked at \[rad or m\]: a plant URDF of the whole
    /// robot locks them too.
    pub locked: heapless::Vec<(Name, f64), MAX_LOCKED>,
    /// Rest posture of the experiment \[m, rad\], in model joint order.
    pub rest: Option<SVector<f64, N>>,
    /// Gains Kp, Kd of the experiment.
    pub gains: Option<Gains<N>>,
}

impl<const N: usize> Model<N> {
    /// The experiment this model carries.
    pub fn setup(&self) -> &Setup<N> {
        &self.setup
    }

    /// A copy carrying `setup`; its rest posture must be finite and inside
    /// the position limits, its locked positions finite.
    pub fn with_setup(&self, setup: Setup<N>) -> Result<Self> {
        for (_, p) in &setup.locked {
            check_finite("locked joint position", &[*p])?;
        }
        if let Some(r) = &setup.rest {
            check_finite("rest posture", r.as_slice())?;
            self.check_position_limits(r)?;
        }
        if let Some(g) = &setup.gains {
            Gains::new(g.kp, g.kd)?;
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
