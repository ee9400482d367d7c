//! Writing a model (e.g. an identified one) as URDF that
//! `anat_core::UrdfModel` reads back to the same parameters.
//!
//! What is written, per active joint of the model: one link carrying that
//! joint's whole body inertia (the model has already lumped fixed and locked
//! links into it, so they are not written: the lumped children are gone and
//! their mass is on the carrying link), the joint with its placement, axis,
//! limits and `<dynamics damping friction>` (viscous, Coulomb), and a
//! `<transmission>` declaring the armature as Drake writes drives:
//! `<drake:rotor_inertia value="armature"/>` behind `<drake:gear_ratio
//! value="1"/>` (armature = N² J with N = 1). The tip becomes a fixed joint
//! to an inertia-free link named after it. The experiment the model carries
//! (tip, rest posture, gains, and the locked joints, folded into the links
//! and so written `lumped="true"`) goes into an `<anat:experiment>` element
//! (`anat_core::urdf_experiment`), so `anat --urdf` on the file runs the same
//! experiment as on the model. Numbers are written in Rust's
//! shortest round-trip form, so reading the file back gives the model's
//! values to the last bit but for the rotation of placements (written as
//! roll-pitch-yaw).

use anat_core::model::BASE;
use anat_core::{JointKind, Model, Se3};
use nalgebra::Matrix3;
use std::fmt::Write;

/// URDF roll, pitch, yaw of a rotation (`R = Rz(yaw) Ry(pitch) Rx(roll)`).
fn rpy(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).atan2((r[(2, 1)].powi(2) + r[(2, 2)].powi(2)).sqrt());
    if r[(2, 1)].abs() < 1e-300 && r[(2, 2)].abs() < 1e-300 {
        // Gimbal lock: put the whole rotation about z into yaw.
        return [0.0, pitch, (-r[(0, 1)]).atan2(r[(1, 1)])];
    }
    [
        r[(2, 1)].atan2(r[(2, 2)]),
        pitch,
        r[(1, 0)].atan2(r[(0, 0)]),
    ]
}

fn origin(x: &Se3) -> String {
    let [r, p, y] = rpy(&x.rot);
    format!(
        "<origin xyz=\"{:?} {:?} {:?}\" rpy=\"{r:?} {p:?} {y:?}\"/>",
        x.trans.x, x.trans.y, x.trans.z
    )
}

/// Unset (infinite) limits are written as the loader's "not specified".
fn finite_or_zero(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The link name of body `i`: `<joint>_link`, unless the tip has that name.
fn link_name<const N: usize>(model: &Model<N>, i: usize) -> String {
    let name = format!("{}_link", model.joint_names()[i].as_str());
    if model.tip().is_some_and(|t| name == t.name.as_str()) {
        format!("{name}_body")
    } else {
        name
    }
}

/// `model` as URDF text (see the module documentation for what is written);
/// `comment` goes into an XML comment at the top (`--` is replaced).
pub fn to_urdf<const N: usize>(model: &Model<N>, comment: &str) -> String {
    let mut s = String::new();
    let base = "base_link";
    let _ = writeln!(s, "<?xml version=\"1.0\"?>");
    let _ = writeln!(s, "<!-- {} -->", comment.replace("--", "- -"));
    let _ = writeln!(
        s,
        "<robot name=\"{}\" xmlns:drake=\"http://drake.mit.edu\" xmlns:anat=\"{}\">",
        model.robot_name(),
        anat_core::urdf_experiment::NAMESPACE
    );
    s.push_str(&anat_core::urdf_experiment::element(model));
    let _ = writeln!(s, "  <link name=\"{base}\"/>");
    let parent_link = |p: usize| {
        if p == BASE {
            base.to_string()
        } else {
            link_name(model, p)
        }
    };
    for i in 0..N {
        let jn = model.joint_names()[i].as_str();
        let kind = model.joints()[i];
        let lim = model.limits()[i];
        let bounded = lim.lower.is_finite() && lim.upper.is_finite();
        let ty = match (kind.is_revolute(), bounded) {
            (true, true) => "revolute",
            (true, false) => "continuous",
            (false, _) => "prismatic",
        };
        let (lo, hi) = if bounded {
            (lim.lower, lim.upper)
        } else {
            (0.0, 0.0)
        };
        let a = JointKind::axis(&kind);
        let _ = writeln!(s, "  <joint name=\"{jn}\" type=\"{ty}\">");
        let _ = writeln!(
            s,
            "    <parent link=\"{}\"/>",
            parent_link(model.parents()[i])
        );
        let _ = writeln!(s, "    <child link=\"{}\"/>", link_name(model, i));
        let _ = writeln!(s, "    {}", origin(&model.placements()[i]));
        let _ = writeln!(s, "    <axis xyz=\"{:?} {:?} {:?}\"/>", a.x, a.y, a.z);
        let _ = writeln!(
            s,
            "    <limit lower=\"{lo:?}\" upper=\"{hi:?}\" effort=\"{:?}\" velocity=\"{:?}\"/>",
            finite_or_zero(lim.effort),
            finite_or_zero(lim.velocity)
        );
        let _ = writeln!(
            s,
            "    <dynamics damping=\"{:?}\" friction=\"{:?}\"/>",
            model.damping()[i],
            model.coulomb()[i]
        );
        let _ = writeln!(s, "  </joint>");
        let y = &model.inertias()[i];
        let c = y.com;
        let ic = y.rot_inertia;
        let _ = writeln!(s, "  <link name=\"{}\">", link_name(model, i));
        if y.mass > 0.0 {
            let _ = writeln!(s, "    <inertial>");
            let _ = writeln!(
                s,
                "      <origin xyz=\"{:?} {:?} {:?}\" rpy=\"0 0 0\"/>",
                c.x, c.y, c.z
            );
            let _ = writeln!(s, "      <mass value=\"{:?}\"/>", y.mass);
            let _ = writeln!(
                s,
                "      <inertia ixx=\"{:?}\" ixy=\"{:?}\" ixz=\"{:?}\" iyy=\"{:?}\" iyz=\"{:?}\" izz=\"{:?}\"/>",
                ic[(0, 0)],
                ic[(0, 1)],
                ic[(0, 2)],
                ic[(1, 1)],
                ic[(1, 2)],
                ic[(2, 2)]
            );
            let _ = writeln!(s, "    </inertial>");
        }
        let _ = writeln!(s, "  </link>");
    }
    // A tipless model is written without a tip link.
    if let Some(tip) = model.tip() {
        let tn = tip.name.as_str();
        let _ = writeln!(s, "  <joint name=\"{tn}_fixed\" type=\"fixed\">");
        let _ = writeln!(s, "    <parent link=\"{}\"/>", parent_link(tip.body));
        let _ = writeln!(s, "    <child link=\"{tn}\"/>");
        let _ = writeln!(s, "    {}", origin(&tip.placement));
        let _ = writeln!(s, "  </joint>");
        let _ = writeln!(s, "  <link name=\"{tn}\"/>");
    }
    for i in 0..N {
        let jn = model.joint_names()[i].as_str();
        let _ = writeln!(
            s,
            "  <transmission name=\"{jn}_drive\">\n    <type>transmission_interface/SimpleTransmission</type>\n    \
             <joint name=\"{jn}\"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>\n    \
             <actuator name=\"{jn}_motor\"><drake:rotor_inertia value=\"{:?}\"/><drake:gear_ratio value=\"1\"/></actuator>\n  \
             </transmission>",
            model.armature()[i]
        );
    }
    let _ = writeln!(s, "</robot>");
    s
}
