//! Physical consistency of a link's rotational inertia (about its centre of
//! mass) and its repair to the nearest consistent one (feature `std`).
//!
//! A rotational inertia is physical when its principal moments λ satisfy the
//! triangle inequalities λᵢ ≤ λⱼ + λₖ (which imply λ ≥ 0). CAD exports often
//! break them slightly; Pinocchio accepts such files and MuJoCo repairs them on
//! request (`balanceinertia`).

use core::fmt;
use nalgebra::{Matrix3, Vector3};

/// What to do with a link inertia that is not physically consistent
/// (the `inertia` option of the loader, CLI and Python).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum InertiaPolicy {
    /// Load it as written and add a [`crate::urdf::LoadWarning`] (Pinocchio loads such files).
    #[default]
    Warn,
    /// Refuse the file with [`crate::UrdfError::InvalidValue`].
    Strict,
    /// Replace it by the nearest consistent inertia and report the change.
    Balance,
}

impl InertiaPolicy {
    /// Every policy, by the name the options use.
    pub const NAMES: [(&'static str, Self); 3] = [
        ("warn", Self::Warn),
        ("strict", Self::Strict),
        ("balance", Self::Balance),
    ];
    /// The option value naming this policy.
    pub fn name(self) -> &'static str {
        match self {
            Self::Warn => "warn",
            Self::Strict => "strict",
            Self::Balance => "balance",
        }
    }
}

impl core::str::FromStr for InertiaPolicy {
    type Err = crate::urdf::OptionValueError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::NAMES
            .iter()
            .find(|(n, _)| *n == s)
            .map(|(_, p)| *p)
            .ok_or_else(|| crate::urdf::OptionValueError {
                option: "inertia",
                value: s.into(),
                known: "warn, strict, balance",
            })
    }
}

/// How a rotational inertia breaks physics, in kg·m².
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum InertiaViolation {
    /// The smallest principal moment is negative (not positive semi-definite).
    Negative {
        /// That moment \[kg·m²\].
        moment: f64,
    },
    /// The largest principal moment exceeds the sum of the other two.
    Triangle {
        /// The largest moment \[kg·m²\].
        moment: f64,
        /// The sum of the other two \[kg·m²\].
        others: f64,
    },
}

impl InertiaViolation {
    /// By how much the inequality is violated \[kg·m²\] (> 0).
    pub fn excess(&self) -> f64 {
        match *self {
            Self::Negative { moment } => -moment,
            Self::Triangle { moment, others } => moment - others,
        }
    }
}

impl fmt::Display for InertiaViolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::Negative { moment } => write!(
                f,
                "principal moment {moment:.3e} kg·m² is negative (inertia not positive semi-definite)"
            ),
            Self::Triangle { moment, others } => write!(
                f,
                "principal moment {moment:.3e} kg·m² exceeds the sum of the other two ({others:.3e} kg·m²) by {:.3e} kg·m² (triangle inequality)",
                moment - others
            ),
        }
    }
}

/// Principal moments in ascending order.
pub fn principal_moments(ic: &Matrix3<f64>) -> [f64; 3] {
    let e = ic.symmetric_eigenvalues();
    let mut m = [e[0], e[1], e[2]];
    m.sort_by(f64::total_cmp);
    m
}

/// The violation of `ic` (symmetric, finite), if any. The tolerances are the
/// model's own (`Model::from_bodies`): 1e-12 relative for a negative moment,
/// 1e-9 relative for the triangle inequality.
pub fn check(ic: &Matrix3<f64>) -> Option<InertiaViolation> {
    let m = principal_moments(ic);
    if m[0] < -1e-12 * (1.0 + ic.norm()) {
        return Some(InertiaViolation::Negative { moment: m[0] });
    }
    let sum = m[0] + m[1] + m[2];
    if m[2] > sum - m[2] + 1e-9 * (1.0 + sum) {
        return Some(InertiaViolation::Triangle {
            moment: m[2],
            others: m[0] + m[1],
        });
    }
    None
}

/// A repaired inertia.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Balanced {
    /// The consistent inertia, same principal axes.
    pub inertia: Matrix3<f64>,
    /// Principal moments before, ascending \[kg·m²\].
    pub before: [f64; 3],
    /// The same moments after \[kg·m²\].
    pub after: [f64; 3],
    /// Frobenius norm of the change \[kg·m²\].
    pub change: f64,
}

/// The nearest consistent inertia to `ic` in the Frobenius norm, keeping its
/// principal axes: the Euclidean projection of the principal moments onto the
/// convex cone {λᵢ ≤ λⱼ + λₖ}.
pub fn balance(ic: &Matrix3<f64>) -> Balanced {
    let eig = ic.symmetric_eigen();
    let l = eig.eigenvalues;
    let after = project_to_cone(l);
    let inertia = eig.eigenvectors * Matrix3::from_diagonal(&after) * eig.eigenvectors.transpose();
    let inertia = (inertia + inertia.transpose()) * 0.5;
    // Order both by the original moments so `before[i]` maps to `after[i]`.
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&a, &b| l[a].total_cmp(&l[b]));
    Balanced {
        inertia,
        before: idx.map(|i| l[i]),
        after: idx.map(|i| after[i]),
        change: (after - l).norm(),
    }
}

/// Projection onto the closed convex cone K = {λ : λᵢ ≤ λⱼ + λₖ ∀ i}: the
/// nearest point lies in the relative interior of a face of K, so it is the
/// nearest of the feasible projections onto each face's span (K itself, its
/// three facets, its three edge rays, the apex).
fn project_to_cone(l: Vector3<f64>) -> Vector3<f64> {
    let scale = 1.0 + l.abs().max();
    let feasible =
        |x: &Vector3<f64>| (0..3).all(|i| x[i] <= x[(i + 1) % 3] + x[(i + 2) % 3] + 1e-14 * scale);
    if feasible(&l) {
        return l;
    }
    let mut candidates: [Vector3<f64>; 7] = [Vector3::zeros(); 7];
    for i in 0..3 {
        // Facet λᵢ = λⱼ + λₖ, normal eᵢ − eⱼ − eₖ.
        let mut n = Vector3::from_element(-1.0);
        n[i] = 1.0;
        candidates[i] = l - n * (n.dot(&l) / 3.0);
        // Edge where the other two facets meet: λᵢ = 0, λⱼ = λₖ.
        let mut d = Vector3::from_element(1.0);
        d[i] = 0.0;
        candidates[3 + i] = d * (d.dot(&l) / 2.0).max(0.0);
    }
    // candidates[6] is the apex.
    let mut best = Vector3::zeros();
    let mut dist = f64::INFINITY;
    for c in candidates.iter().filter(|c| feasible(c)) {
        let e = (c - l).norm();
        if e < dist {
            dist = e;
            best = *c;
        }
    }
    // A facet projection carries rounding: land exactly on the cone.
    let max = (0..3).fold(0, |a, i| if best[i] > best[a] { i } else { a });
    let others = best[(max + 1) % 3] + best[(max + 2) % 3];
    if best[max] > others {
        best[max] = others;
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_triangle_violation_moves_the_moments_by_a_third_each() {
        // λ = (1, 2, 4): excess 1, nearest point (4/3, 7/3, 11/3) by hand.
        let b = balance(&Matrix3::from_diagonal(&Vector3::new(1.0, 2.0, 4.0)));
        let want = [4.0 / 3.0, 7.0 / 3.0, 11.0 / 3.0];
        for i in 0..3 {
            assert!((b.after[i] - want[i]).abs() < 1e-14, "{:?}", b.after);
        }
        assert!((b.change - (3.0f64).sqrt() / 3.0).abs() < 1e-14);
        assert!(check(&b.inertia).is_none());
    }

    #[test]
    fn a_consistent_inertia_is_unchanged() {
        let i = Matrix3::new(0.3, 0.01, 0.0, 0.01, 0.25, 0.02, 0.0, 0.02, 0.2);
        assert!(check(&i).is_none());
        let b = balance(&i);
        assert!(b.change < 1e-15);
        assert!((b.inertia - i).norm() < 1e-14);
    }

    #[test]
    fn a_negative_moment_is_reported_and_repaired() {
        // λ = (−1, 1, 1) breaks two facets; each facet projection breaks the
        // other, so the nearest cone point is on their edge λ₁ = 0, λ₂ = λ₃:
        // (0, 1, 1), at distance 1.
        let i = Matrix3::from_diagonal(&Vector3::new(-1.0, 1.0, 1.0));
        assert!(matches!(check(&i), Some(InertiaViolation::Negative { moment }) if moment == -1.0));
        let b = balance(&i);
        assert!((b.after[0]).abs() < 1e-15 && (b.after[1] - 1.0).abs() < 1e-15);
        assert!((b.change - 1.0).abs() < 1e-15);
        assert!(check(&b.inertia).is_none());
    }

    #[test]
    fn the_policy_names_parse_and_others_do_not() {
        for (n, p) in InertiaPolicy::NAMES {
            assert_eq!(n.parse::<InertiaPolicy>(), Ok(p));
            assert_eq!(p.name(), n);
        }
        let e = "lenient".parse::<InertiaPolicy>().unwrap_err();
        assert!(e.to_string().contains("lenient") && e.to_string().contains("balance"));
    }
}
