//! The embedded ANAT robot (paper §III; geometry and assumptions in docs/design.md).

use crate::model::Model;
use crate::urdf::{UrdfModel, UrdfOptions};

/// The ANAT URDF, all 7 joints (geometry of eq. 5; inertial data assumed).
pub const ANAT_URDF: &str = include_str!("../models/anat.urdf");

/// Assumed lengths (docs/design.md) \[m\]: `(L1, L2, L, L3, L4)`.
pub const ANAT_LENGTHS: (f64, f64, f64, f64, f64) = (0.10, 0.30, 0.20, 0.12, 0.10);

/// Tool position of the ANAT from the paper's eq. (5): `q` = (q1 … q5), `q6` the
/// locked pitch. Independent of the URDF; used to check it.
pub fn anat_eq5(q: &[f64; 5], q6: f64) -> [f64; 3] {
    let (l1, l2, l, l3, l4) = ANAT_LENGTHS;
    let c = libm::cos;
    let s = libm::sin;
    let q2345 = q[1] + q[2] + q[3] + q[4];
    let q234 = q[1] + q[2] + q[3];
    let q23 = q[1] + q[2];
    [
        l4 * c(q2345) * s(q6) + l3 * c(q2345) + l * (c(q234) + c(q23) + c(q[1])) + l1,
        l4 * s(q2345) * s(q6) + l3 * s(q2345) + l * (s(q234) + s(q23) + s(q[1])),
        -l4 * c(q6) + l2 + q[0],
    ]
}

/// Reflected rotor inertia of the ANAT drives (*assumed*): `N² J_rotor` for a
/// 5.0e-6 kg·m² rotor behind a 100:1 gearbox on joints 2–4 (0.05 kg·m²), a
/// 2.0e-6 kg·m² rotor behind 100:1 on joint 5 (0.02 kg·m²), and 0.5 kg of
/// reflected screw-drive inertia on the lift. URDF has no field for it.
pub const ANAT_ARMATURE: [(&str, f64); 5] = [
    ("joint1", 0.5),
    ("joint2", 0.05),
    ("joint3", 0.05),
    ("joint4", 0.05),
    ("joint5", 0.02),
];

/// URDF options of the paper's experiment: tip "tool", joints 6 and 7 locked,
/// the drives' armature of [`ANAT_ARMATURE`].
pub fn anat_options(q6: f64, q7: f64) -> UrdfOptions {
    let mut o = UrdfOptions::default()
        .with_tip("tool")
        .lock("joint6", q6)
        .lock("joint7", q7);
    for (j, a) in ANAT_ARMATURE {
        o = o.armature(j, a);
    }
    o
}

impl Model<5> {
    /// The 5-DOF experiment model: embedded ANAT with joints 6, 7 locked at 0
    /// (tool pointing down).
    pub fn anat() -> Self {
        // The embedded URDF is fixed and tested; building it cannot fail.
        #[allow(clippy::expect_used)]
        Self::anat_locked(0.0, 0.0).expect("embedded ANAT URDF is valid")
    }

    /// The 5-DOF experiment model with joints 6, 7 locked at `q6`, `q7` \[rad\].
    pub fn anat_locked(q6: f64, q7: f64) -> crate::Result<Self> {
        UrdfModel::from_str_labeled(ANAT_URDF, "anat.urdf (embedded)", &anat_options(q6, q7))?
            .build()
    }
}
