//! The embedded ANAT robot (paper §III) and ANAT trunks of any module count.

use crate::control::Gains;
use crate::experiment::anat_rest;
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

/// Module counts [`anat_trunk_urdf`] accepts: `k` is the trunk's DOF.
pub const ANAT_TRUNK_MODULES: core::ops::RangeInclusive<usize> = 3..=30;

/// Length of one arm module of the `k`-module trunk \[m\]: the ANAT's three
/// modules of length `L` share their total reach, `3 L / (k − 2)`.
pub fn anat_trunk_module_length(k: usize) -> f64 {
    3.0 * ANAT_LENGTHS.2 / (k as f64 - 2.0)
}

fn check_modules(k: usize) -> crate::Result<()> {
    if ANAT_TRUNK_MODULES.contains(&k) {
        Ok(())
    } else {
        Err(crate::Error::OutOfRange {
            what: "ANAT trunk modules",
            value: k as f64,
            expected: "3 ..= 30",
        })
    }
}

/// Name of joint `j` (counted from 1) of a trunk: `joint<j>`, as in the ANAT.
fn joint_name(j: usize) -> std::string::String {
    std::format!("joint{j}")
}

/// URDF of the ANAT trunk with `k` modules (`k` ∈ [`ANAT_TRUNK_MODULES`]):
/// `joint1` the lift, `joint2 … joint(k−1)` arm modules revolving about z,
/// `joint<k>` the wrist, `joint<k+1>` (tool pitch) and `joint<k+2>` (roll) as
/// the ANAT's joints 6 and 7. `k = 5` is the embedded ANAT, number for number.
///
/// Scaling from the ANAT (keeps reach and total mass, so the same workspace
/// and the same lift load): with `ρ = 3 / (k − 2)`, each arm module is `ρ L`
/// long, weighs `ρ · 0.5 kg` (a 50 mm × 50 mm box, its inertia recomputed for
/// the new length) and its drive's armature is `ρ · 0.05 kg·m²` (a smaller
/// motor for a smaller module). Lift, wrist, tool, friction and limits are the
/// ANAT's. Lengths and masses are written exactly (shortest round-trip
/// decimal), inertias with 4 significant digits like the ANAT file.
pub fn anat_trunk_urdf(k: usize) -> crate::Result<std::string::String> {
    trunk_text(k, None)
}

/// [`anat_trunk_urdf`] carrying its experiment, so that loading it with
/// default options gives the trunk's experiment model (`anat --modules k`
/// loads it as `anat --urdf` loads a file): an `<anat:experiment>`
/// (docs/design.md) with tip "tool", the tool pitch and roll locked at
/// `q_pitch`, `q_roll` \[rad\], the rest posture of [`anat_trunk_rest`] and
/// the gains of [`anat_trunk_gains`]; and the drives' armature of
/// [`anat_trunk_armature`] as `<transmission>`s (rotor inertia, gear ratio 1).
/// Numbers in Rust's shortest round-trip form.
pub fn anat_trunk_experiment_urdf(
    k: usize,
    q_pitch: f64,
    q_roll: f64,
) -> crate::Result<std::string::String> {
    crate::error::check_finite("tool pitch and roll", &[q_pitch, q_roll])?;
    trunk_text(k, Some((q_pitch, q_roll)))
}

fn list(v: &[f64]) -> std::string::String {
    use core::fmt::Write;
    let mut s = std::string::String::new();
    for (i, x) in v.iter().enumerate() {
        let _ = write!(s, "{}{x:?}", if i == 0 { "" } else { " " });
    }
    s
}

/// The trunk's URDF; with `Some((pitch, roll))` also its experiment.
fn trunk_text(k: usize, experiment: Option<(f64, f64)>) -> crate::Result<std::string::String> {
    use core::fmt::Write;
    check_modules(k)?;
    let rho = 3.0 / (k as f64 - 2.0);
    let (l1, l2, l, l3, _) = ANAT_LENGTHS;
    let lm = rho * l;
    let mm = 0.5 * rho;
    let box_i = |m: f64, a: f64, b: f64| m / 12.0 * (a * a + b * b);
    let mut s = std::string::String::new();
    // Writing into a String cannot fail.
    let _ = write!(
        s,
        r#"<?xml version="1.0"?>
<!-- ANAT trunk with {k} modules, generated by anat_core::robots::anat_trunk_urdf({k}):
     the ANAT (anat.urdf) with its three arm modules replaced by {n} modules of
     length {lm:.4} m and mass {mm:.4} kg each (same reach, same mass). -->
<robot name="anat_trunk{k}"{ns}>
{exp}  <link name="base_link"/>
  <joint name="joint1" type="prismatic">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.15" upper="0.15" effort="200" velocity="0.5"/>
    <dynamics damping="5.0" friction="2.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.05 0 0.15" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0200" ixy="0" ixz="0" iyy="0.0210" iyz="0" izz="0.0025"/>
    </inertial>
  </link>
"#,
        n = k - 2,
        ns = if experiment.is_some() {
            r#" xmlns:anat="urn:anat:experiment" xmlns:drake="http://drake.mit.edu""#
        } else {
            ""
        },
        exp = match experiment {
            None => std::string::String::new(),
            Some((pitch, roll)) => {
                let (kp, kd) = trunk_gains(k);
                std::format!(
                    r#"  <anat:experiment tip="tool" rest="{rest}">
    <anat:lock joint="joint{jp}" position="{pitch:?}"/>
    <anat:lock joint="joint{jr}" position="{roll:?}"/>
    <anat:gains kp="{kp}" kd="{kd}"/>
  </anat:experiment>
"#,
                    rest = list(&trunk_rest(k)),
                    jp = k + 1,
                    jr = k + 2,
                    kp = list(&kp),
                    kd = list(&kd),
                )
            }
        },
    );
    // Revolute z joints 2..=k: modules, then the wrist (link of length L3).
    for j in 2..=k {
        let wrist = j == k;
        let origin = if j == 2 {
            std::format!("{l1} 0 {l2}")
        } else {
            std::format!("{lm} 0 0")
        };
        let (len, m, effort, vel) = if wrist {
            (l3, 0.3, 5, 3.0)
        } else {
            (lm, mm, 10, 2.0)
        };
        let _ = write!(
            s,
            r#"  <joint name="joint{j}" type="revolute">
    <parent link="link{p}"/>
    <child link="link{j}"/>
    <origin xyz="{origin}" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="{effort}" velocity="{vel:.1}"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link{j}">
    <inertial>
      <origin xyz="{c} 0 0" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{ixx:.3e}" ixy="0" ixz="0" iyy="{iyy:.3e}" iyz="0" izz="{iyy:.3e}"/>
    </inertial>
  </link>
"#,
            p = j - 1,
            c = len / 2.0,
            ixx = box_i(m, 0.05, 0.05),
            iyy = box_i(m, len, 0.05),
        );
    }
    let (jp, jr) = (k + 1, k + 2);
    let _ = write!(
        s,
        r#"  <joint name="joint{jp}" type="revolute">
    <parent link="link{k}"/>
    <child link="link{jp}"/>
    <origin xyz="{l3} 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-1.6" upper="1.6" effort="3" velocity="3.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link{jp}">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="0.2"/>
      <inertia ixx="1.017e-4" ixy="0" ixz="0" iyy="1.017e-4" iyz="0" izz="8.333e-5"/>
    </inertial>
  </link>
  <joint name="joint{jr}" type="continuous">
    <parent link="link{jp}"/>
    <child link="link{jr}"/>
    <origin xyz="0 0 -0.06" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit effort="1" velocity="5.0"/>
    <dynamics damping="0.05" friction="0.02"/>
  </joint>
  <link name="link{jr}">
    <inertial>
      <origin xyz="0 0 -0.02" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="2.083e-5" ixy="0" ixz="0" iyy="2.083e-5" iyz="0" izz="1.500e-5"/>
    </inertial>
  </link>
  <joint name="tool_joint" type="fixed">
    <parent link="link{jr}"/>
    <child link="tool"/>
    <origin xyz="0 0 -0.04" rpy="0 0 0"/>
  </joint>
  <link name="tool"/>
"#
    );
    if experiment.is_some() {
        for (j, a) in trunk_armature(k).iter().enumerate() {
            let j = j + 1;
            let _ = write!(
                s,
                r#"  <transmission name="drive{j}">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="joint{j}"/>
    <actuator name="motor{j}">
      <drake:rotor_inertia value="{a:?}"/>
    </actuator>
  </transmission>
"#
            );
        }
    }
    s.push_str("</robot>\n");
    Ok(s)
}

/// Armature of the trunk's active joints (`ρ = 3 / (k − 2)`): lift 0.5 kg,
/// arm modules `ρ · 0.05 kg·m²`, wrist 0.02 kg·m² — [`ANAT_ARMATURE`] for k = 5.
pub fn anat_trunk_armature(k: usize) -> crate::Result<std::vec::Vec<f64>> {
    check_modules(k)?;
    Ok(trunk_armature(k))
}

fn trunk_armature(k: usize) -> std::vec::Vec<f64> {
    let rho = 3.0 / (k as f64 - 2.0);
    (1..=k)
        .map(|j| match j {
            1 => ANAT_ARMATURE[0].1,
            j if j == k => ANAT_ARMATURE[4].1,
            _ => ANAT_ARMATURE[1].1 * rho,
        })
        .collect()
}

/// URDF options of the `k`-module trunk: tip "tool", the tool pitch and roll
/// (`joint<k+1>`, `joint<k+2>`) locked at `q_pitch`, `q_roll`, the armature of
/// [`anat_trunk_armature`]. [`anat_options`] for k = 5.
pub fn anat_trunk_options(k: usize, q_pitch: f64, q_roll: f64) -> crate::Result<UrdfOptions> {
    let armature = anat_trunk_armature(k)?;
    let mut o = UrdfOptions::default()
        .with_tip("tool")
        .lock(&joint_name(k + 1), q_pitch)
        .lock(&joint_name(k + 2), q_roll);
    for (j, a) in armature.iter().enumerate() {
        o = o.armature(&joint_name(j + 1), *a);
    }
    Ok(o)
}

/// Linear interpolation of the ANAT's three arm-module values `v` (joints 2,
/// 3, 4) along the `n` arm modules of a trunk: module `m` (0-based) at
/// `t = m / (n − 1)` between the ANAT's modules at t = 0, ½, 1.
fn along_modules(v: [f64; 3], m: usize, n: usize) -> f64 {
    if n <= 1 {
        return v[0];
    }
    let t = 2.0 * m as f64 / (n - 1) as f64;
    if t <= 1.0 {
        v[0] + (v[1] - v[0]) * t
    } else {
        v[1] + (v[2] - v[1]) * (t - 1.0)
    }
}

impl<const K: usize> Model<K> {
    /// The `K`-module ANAT trunk ([`anat_trunk_urdf`]) with the tool pitch and
    /// roll locked at 0 (tool pointing down). `Model::<5>::anat_trunk()` is
    /// [`Model::anat`].
    pub fn anat_trunk() -> crate::Result<Self> {
        Self::anat_trunk_locked(0.0, 0.0)
    }

    /// The `K`-module trunk with the tool pitch and roll locked at `q_pitch`,
    /// `q_roll` \[rad\], from [`anat_trunk_experiment_urdf`]: it carries its
    /// experiment, so [`Gains::default_for`] gives [`anat_trunk_gains`] and
    /// the plan's default rest posture is [`anat_trunk_rest`].
    pub fn anat_trunk_locked(q_pitch: f64, q_roll: f64) -> crate::Result<Self> {
        let text = anat_trunk_experiment_urdf(K, q_pitch, q_roll)?;
        let label = std::format!("anat_trunk{K}.urdf (generated)");
        let opts = UrdfOptions::default();
        // Past the dispatch limit (MAX_DOF) too: K is fixed at compile time here.
        UrdfModel::from_str_capped(&text, &label, &opts, *ANAT_TRUNK_MODULES.end())?.build()
    }
}

/// Gains of the `K`-module trunk, from the paper's ([`Gains::paper`] for
/// K = 5): the lift's and the wrist's unchanged; the arm modules' interpolated
/// linearly along the trunk between the paper's joints 2, 3, 4 (base, middle,
/// last module). Per-joint values are not rescaled: the trunk keeps the
/// ANAT's reach and mass, and its revolute joints carry no gravity load.
pub fn anat_trunk_gains<const K: usize>() -> crate::Result<Gains<K>> {
    check_modules(K)?;
    let (kp, kd) = trunk_gains(K);
    Gains::new(
        nalgebra::SVector::from_column_slice(&kp),
        nalgebra::SVector::from_column_slice(&kd),
    )
}

/// (Kp, Kd) of [`anat_trunk_gains`] for `k` modules (`k` checked by the caller).
fn trunk_gains(k: usize) -> (std::vec::Vec<f64>, std::vec::Vec<f64>) {
    let p = Gains::<5>::paper();
    let pick = |g: &nalgebra::SVector<f64, 5>, j: usize| match j {
        0 => g[0],
        j if j == k - 1 => g[4],
        _ => along_modules([g[1], g[2], g[3]], j - 1, k - 2),
    };
    (
        (0..k).map(|j| pick(&p.kp, j)).collect(),
        (0..k).map(|j| pick(&p.kd, j)).collect(),
    )
}

/// Rest posture of the `K`-module trunk ([`anat_rest`] for K = 5): lift at 0,
/// wrist at the ANAT's 0.4 rad, and each arm module bent by the ANAT's bend
/// per unit length at its place along the trunk (interpolated between the
/// ANAT's 0.4, 0.5, 0.5 rad per module of length L), times `ρ = 3/(K − 2)`.
/// A long trunk so rests on a smooth arc of about the ANAT's total bend
/// (≈ 1.4 rad), far from its joint limits and from the straight (singular)
/// posture.
pub fn anat_trunk_rest<const K: usize>() -> crate::Result<nalgebra::SVector<f64, K>> {
    check_modules(K)?;
    Ok(nalgebra::SVector::from_column_slice(&trunk_rest(K)))
}

/// [`anat_trunk_rest`] for `k` modules (`k` checked by the caller).
fn trunk_rest(k: usize) -> std::vec::Vec<f64> {
    let r = anat_rest();
    let rho = 3.0 / (k as f64 - 2.0);
    (0..k)
        .map(|j| match j {
            0 => r[0],
            j if j == k - 1 => r[4],
            _ => rho * along_modules([r[1], r[2], r[3]], j - 1, k - 2),
        })
        .collect()
}
