//! The crate's error type. Every variant carries the evidence: which argument,
//! which index, which value.

/// Errors of `anat-core`. No function of this crate panics on user input; it
/// returns one of these instead.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A slice or vector argument has the wrong length (on a `DynModel`, a
    /// joint vector whose length is not the model's DOF; see [`crate::checked`]).
    #[error("`{what}` has length {got}, expected {expected}")]
    DimensionMismatch {
        /// The argument.
        what: &'static str,
        /// Required length.
        expected: usize,
        /// Given length.
        got: usize,
    },
    /// An input contains NaN or ±∞.
    #[error("`{what}`: entry {} is not finite ({value})", index + 1)]
    NonFinite {
        /// The argument.
        what: &'static str,
        /// First offending index (from 0; the message counts from 1).
        index: usize,
        /// The value found.
        value: f64,
    },
    /// The model has a different number of active joints than the requested type.
    #[error("the model has {got} active joints, but a {expected}-DOF model was requested")]
    DofMismatch {
        /// DOF of the compile-time model type.
        expected: usize,
        /// DOF described by the input.
        got: usize,
    },
    /// A body description is invalid (used by [`crate::Model::from_bodies`]).
    #[error("body {} (joint {}): {reason} (value {value})", body + 1, body + 1)]
    InvalidBody {
        /// Index of the body, in model order (from 0; the message counts from 1).
        body: usize,
        /// What is wrong.
        reason: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A matrix that must be invertible is (numerically) singular.
    #[error("{what} is singular (smallest singular value / pivot {value:e})")]
    Singular {
        /// Which matrix.
        what: &'static str,
        /// Smallest singular value or pivot found.
        value: f64,
    },
    /// Forward dynamics at a configuration where the mass matrix is singular:
    /// joint `joint` (with its subtree) moves no inertia about its axis, so no
    /// acceleration answers the torque ([`crate::checked::try_aba`]).
    #[error(
        "the mass matrix is singular: joint {} '{name}' moves no inertia about its axis (articulated inertia {pivot:e} {unit}); forward dynamics has no solution",
        joint + 1
    )]
    SingularMassMatrix {
        /// The joint, in model order (from 0; the message counts from 1).
        joint: usize,
        /// Its name (cut to 48 bytes).
        name: heapless::String<48>,
        /// The articulated-body pivot `Sᵀ I_A S` + armature found.
        pivot: f64,
        /// SI unit of `pivot` (kg·m² for a revolute joint, kg for a prismatic one).
        unit: &'static str,
    },
    /// A parameter is out of its valid range.
    #[error("`{what}` = {value} is out of range: {expected}")]
    OutOfRange {
        /// The parameter.
        what: &'static str,
        /// The value given.
        value: f64,
        /// What was expected.
        expected: &'static str,
    },
    /// A workspace target cannot be reached by the arm.
    #[error("target ({x:.4}, {y:.4}, {z:.4}) m is unreachable: residual {residual:.3e} m after {iterations} iterations")]
    Unreachable {
        /// Target x \[m\].
        x: f64,
        /// Target y \[m\].
        y: f64,
        /// Target z \[m\].
        z: f64,
        /// Distance left \[m\].
        residual: f64,
        /// Iterations spent.
        iterations: usize,
    },
    /// The IK cannot follow a trajectory: it is out of reach (or too fast).
    #[error("trajectory at t = {t:.3} s: target ({x:.4}, {y:.4}, {z:.4}) m is out of reach: the IK stays {residual:.3e} m away")]
    OutOfReach {
        /// Time along the trajectory \[s\].
        t: f64,
        /// Target x \[m\].
        x: f64,
        /// Target y \[m\].
        y: f64,
        /// Target z \[m\].
        z: f64,
        /// Distance the IK stays away \[m\].
        residual: f64,
    },
    /// A trajectory violates a joint limit.
    #[error("trajectory at t = {t:.3} s: joint {joint} {quantity} {value:.4} {unit} exceeds its limit {limit:.4} {unit}")]
    LimitViolated {
        /// Time along the trajectory \[s\].
        t: f64,
        /// The joint, counted from 1.
        joint: usize,
        /// "position", "velocity" or "torque".
        quantity: &'static str,
        /// Value reached.
        value: f64,
        /// The limit.
        limit: f64,
        /// SI unit of `value` and `limit` (m, m/s, N or rad, rad/s, N·m).
        unit: &'static str,
    },
    /// A control law name that the registry does not know.
    #[error("unknown control law `{name}`; known: {known}")]
    UnknownLaw {
        /// The name given (cut to 48 bytes).
        name: heapless::String<48>,
        /// The names known.
        known: &'static str,
    },
    /// A joint position (a posture, not a trajectory) is outside its limits.
    #[error(
        "joint {joint} position {value} {unit} is outside its limits [{lower}, {upper}] {unit}"
    )]
    PositionOutOfLimits {
        /// The joint, counted from 1.
        joint: usize,
        /// The position given.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
        /// SI unit (m or rad).
        unit: &'static str,
    },
    /// A tip kinematics call (or a controller, IK, experiment needing a tip)
    /// on a model loaded without a tip: choose a tip link, or use the frame
    /// kinematics with a link of the robot.
    #[error("robot `{robot}` has no tip: choose a tip link or pass a frame")]
    NoTip {
        /// Robot name (cut to 48 bytes).
        robot: heapless::String<48>,
    },
    /// An iterative algorithm did not converge.
    #[error("{what} did not converge in {iterations} iterations")]
    NoConvergence {
        /// Which computation.
        what: &'static str,
        /// Iterations spent.
        iterations: usize,
    },
    /// A URDF problem (parse error or invalid content).
    #[cfg(feature = "std")]
    #[error(transparent)]
    Urdf(#[from] crate::urdf::UrdfError),
}

/// Result alias of this crate.
pub type Result<T> = core::result::Result<T, Error>;

/// Check that every entry of `x` is finite.
#[inline]
pub fn check_finite(what: &'static str, x: &[f64]) -> Result<()> {
    for (index, &value) in x.iter().enumerate() {
        if !value.is_finite() {
            return Err(Error::NonFinite { what, index, value });
        }
    }
    Ok(())
}

/// `s` cut to at most 48 bytes (at a character boundary), for an error that
/// must carry a name without allocating.
pub fn truncated(s: &str) -> heapless::String<48> {
    let mut out = heapless::String::new();
    for c in s.chars() {
        if out.push(c).is_err() {
            break;
        }
    }
    out
}

/// Check a slice length.
#[inline]
pub fn check_len(what: &'static str, x: &[f64], expected: usize) -> Result<()> {
    if x.len() != expected {
        return Err(Error::DimensionMismatch {
            what,
            expected,
            got: x.len(),
        });
    }
    Ok(())
}
