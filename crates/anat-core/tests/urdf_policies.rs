//! Loader policies: inconsistent inertias (warn / strict / balance), mimic
//! joints (independent / coupled / locked) and geometry that is never read.
use anat_core::mimic::{Coupled, MimicLink};
use anat_core::urdf::{InertiaViolation, LoadWarning};
use anat_core::{
    crba, rnea, Coupling, Data, InertiaPolicy, MimicMode, Model, UrdfError, UrdfModel, UrdfOptions,
};
use nalgebra::{DMatrix, DVector, Matrix3, SVector};
use std::path::PathBuf;

fn bad(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/bad_urdf")
        .join(file)
}

fn load(file: &str, opts: &UrdfOptions) -> Result<UrdfModel, UrdfError> {
    UrdfModel::from_file(bad(file), opts)
}

// ---------------------------------------------------------------------------
// Inertia policy.

#[test]
fn warn_loads_a_triangle_violation_and_names_link_and_excess() {
    // l2: principal moments (0.01, 0.01, 0.05) kg·m²: 0.05 > 0.02 by 0.03.
    let u = load("triangle_inertia.urdf", &UrdfOptions::default()).unwrap();
    let [w] = u.warnings() else {
        panic!("{:?}", u.warnings())
    };
    match w {
        LoadWarning::InertiaKept {
            link,
            violation: InertiaViolation::Triangle { moment, others },
            ..
        } => {
            assert_eq!(link, "l2");
            assert!((moment - 0.05).abs() < 1e-15 && (others - 0.02).abs() < 1e-15);
        }
        other => panic!("{other:?}"),
    }
    let msg = w.to_string();
    for word in [
        "triangle_inertia.urdf",
        "link 'l2'",
        "5.000e-2 kg·m²",
        "2.000e-2 kg·m²",
        "by 3.000e-2 kg·m²",
        "triangle inequality",
        "loaded as written",
    ] {
        assert!(msg.contains(word), "`{word}` not in: {msg}");
    }
    // Kept as written, as Pinocchio keeps it: the model builds with it.
    let m: Model<2> = u.build().unwrap();
    assert_eq!(m.inertias()[1].rot_inertia[(2, 2)], 0.05);
}

#[test]
fn warn_loads_a_negative_moment_and_names_it() {
    // l2: [[0.01, 0.05], [0.05, 0.01]] ⊕ 0.01 has eigenvalue 0.01 − 0.05 = −0.04.
    let u = load("non_psd_inertia.urdf", &UrdfOptions::default()).unwrap();
    let [w] = u.warnings() else {
        panic!("{:?}", u.warnings())
    };
    assert!(
        matches!(w, LoadWarning::InertiaKept { link, violation: InertiaViolation::Negative { moment }, .. }
            if link == "l2" && (moment + 0.04).abs() < 1e-15),
        "{w:?}"
    );
    let msg = w.to_string();
    for word in ["link 'l2'", "-4.000e-2 kg·m²", "negative"] {
        assert!(msg.contains(word), "`{word}` not in: {msg}");
    }
    let m: Model<2> = u.build().unwrap();
    assert_eq!(m.inertias()[1].rot_inertia[(0, 1)], 0.05);
}

#[test]
fn strict_refuses_both_files() {
    let strict = UrdfOptions::default().inertia(InertiaPolicy::Strict);
    for f in ["triangle_inertia.urdf", "non_psd_inertia.urdf"] {
        let e = load(f, &strict).unwrap_err();
        assert!(
            matches!(&e, UrdfError::InvalidValue { element, attribute: "inertia", .. } if element == "link 'l2' <inertial>"),
            "{e:?}"
        );
    }
}

#[test]
fn balance_moves_a_triangle_violation_onto_the_facet() {
    // By hand: the nearest point of λ = (0.01, 0.01, 0.05) with λ₃ ≤ λ₁ + λ₂
    // moves each moment by excess/3 = 0.01: (0.02, 0.02, 0.04), change √3·0.01.
    let opts = UrdfOptions::default().inertia(InertiaPolicy::Balance);
    let u = load("triangle_inertia.urdf", &opts).unwrap();
    let [LoadWarning::InertiaBalanced {
        link,
        after,
        change,
        ..
    }] = u.warnings()
    else {
        panic!("{:?}", u.warnings())
    };
    assert_eq!(link, "l2");
    for (a, want) in after.iter().zip([0.02, 0.02, 0.04]) {
        assert!((a - want).abs() < 1e-15, "{after:?}");
    }
    assert!((change - 3f64.sqrt() * 0.01).abs() < 1e-15);
    let msg = u.warnings()[0].to_string();
    assert!(
        msg.contains("link 'l2'") && msg.contains("4.000e-2") && msg.contains("1.732e-2 kg·m²"),
        "{msg}"
    );
    let m: Model<2> = u.build().unwrap();
    let i = m.inertias()[1].rot_inertia;
    let want = Matrix3::from_diagonal(&nalgebra::Vector3::new(0.02, 0.02, 0.04));
    assert!((i - want).norm() < 1e-15, "{i}");
}

#[test]
fn balance_repairs_a_negative_moment_to_the_nearest_edge() {
    // λ = (−0.04, 0.01, 0.06) along (1,−1,0)/√2, z, (1,1,0)/√2. The facet
    // projection breaks the other facet, so the nearest point is on their
    // edge {λ₁ = 0, λ₂ = λ₃}: (0, 0.035, 0.035), at distance √0.00285
    // (KKT multipliers 0.0325 and 0.0075, both ≥ 0).
    let opts = UrdfOptions::default().inertia(InertiaPolicy::Balance);
    let u = load("non_psd_inertia.urdf", &opts).unwrap();
    let [LoadWarning::InertiaBalanced { after, change, .. }] = u.warnings() else {
        panic!("{:?}", u.warnings())
    };
    for (a, want) in after.iter().zip([0.0, 0.035, 0.035]) {
        assert!((a - want).abs() < 1e-15, "{after:?}");
    }
    assert!((change - 0.00285f64.sqrt()).abs() < 1e-15);
    let m: Model<2> = u.build().unwrap();
    let i = m.inertias()[1].rot_inertia;
    let want = Matrix3::new(0.0175, 0.0175, 0.0, 0.0175, 0.0175, 0.0, 0.0, 0.0, 0.035);
    assert!((i - want).norm() < 1e-15, "{i}");
}

// ---------------------------------------------------------------------------
// Mimic joints.

fn gripper(mode: MimicMode) -> UrdfOptions {
    UrdfOptions::default().with_tip("tcp").mimic(mode)
}

#[test]
fn by_default_a_mimic_joint_is_independent_and_named_in_a_warning() {
    let u = load("mimic_joint.urdf", &UrdfOptions::default().with_tip("tcp")).unwrap();
    assert_eq!(u.joint_names(), ["j1", "finger_left", "finger_right"]);
    assert!(u.coupling().is_none());
    let [w] = u.warnings() else {
        panic!("{:?}", u.warnings())
    };
    assert!(
        matches!(w, LoadWarning::MimicIndependent { joint, mimicked, multiplier, offset, .. }
            if joint == "finger_right" && mimicked == "finger_left" && *multiplier == -1.0 && *offset == 0.0),
        "{w:?}"
    );
    let msg = w.to_string();
    for word in [
        "joint 'finger_right'",
        "mimics 'finger_left'",
        "independent",
        "coupled",
    ] {
        assert!(msg.contains(word), "`{word}` not in: {msg}");
    }
}

#[test]
fn an_independent_mimic_of_a_missing_joint_loads_as_pinocchio_does() {
    // (example-robot-data's alex_psyonic_hands.urdf has such a <mimic>.)
    let u = load("mimic_unknown_joint.urdf", &gripper(MimicMode::Independent)).unwrap();
    assert_eq!(u.dof(), 3);
    assert!(
        matches!(u.warnings(), [LoadWarning::MimicIndependent { mimicked, .. }] if mimicked == "finger_ghost")
    );
    let e = load("mimic_unknown_joint.urdf", &gripper(MimicMode::Coupled)).unwrap_err();
    assert!(matches!(e, UrdfError::Mimic { .. }), "{e:?}");
}

#[test]
fn coupled_mimic_reduces_the_dynamics_by_the_coupling_matrix() {
    let u = load("mimic_joint.urdf", &gripper(MimicMode::Coupled)).unwrap();
    assert!(u.warnings().is_empty(), "{:?}", u.warnings());
    let c = u.coupling().unwrap();
    assert_eq!(c.dof(), 2);
    assert_eq!(c.independent_joints(), &[0, 1]);
    // G by hand: q_right = −q_left.
    let g = DMatrix::from_row_slice(3, 2, &[1.0, 0.0, 0.0, 1.0, 0.0, -1.0]);
    assert_eq!(c.matrix(), g);
    let mut cm: Coupled<3> = u.build_coupled().unwrap();
    let full: Model<3> = u.build().unwrap();
    let mut d = Data::new(&full);
    let (q_r, v_r, a_r) = ([0.3, 0.12], [-0.7, 0.4], [1.1, -2.0]);
    let q = SVector::<f64, 3>::new(0.3, 0.12, -0.12);
    let v = SVector::<f64, 3>::new(-0.7, 0.4, -0.4);
    let a = SVector::<f64, 3>::new(1.1, -2.0, 2.0);
    assert_eq!(cm.full_positions(&q_r).unwrap(), q);
    // τ_r = Gᵀ τ(q, G v_r, G a_r); M_r = Gᵀ M G.
    let tau = DVector::from_column_slice(rnea(&full, &mut d, &q, &v, &a).as_slice());
    let want_tau = g.transpose() * tau;
    let mut tau_r = [0.0; 2];
    cm.rnea(&q_r, &v_r, &a_r, &mut tau_r).unwrap();
    for k in 0..2 {
        assert!(
            (tau_r[k] - want_tau[k]).abs() < 1e-12,
            "{tau_r:?} {want_tau}"
        );
    }
    let m = DMatrix::from_column_slice(3, 3, crba(&full, &mut d, &q).as_slice());
    let want_m = g.transpose() * &m * &g;
    let mut m_r = [0.0; 4];
    cm.crba(&q_r, &mut m_r).unwrap();
    for k in 0..4 {
        assert!((m_r[k] - want_m[(k / 2, k % 2)]).abs() < 1e-12);
    }
    // Forward dynamics inverts the reduced inverse dynamics.
    let mut ddq = [0.0; 2];
    cm.aba(&q_r, &v_r, &tau_r, &mut ddq).unwrap();
    for k in 0..2 {
        assert!((ddq[k] - a_r[k]).abs() < 1e-10, "{ddq:?}");
    }
    // Kinematics through q(q_r).
    let t = cm.tip_pose(&q_r).unwrap();
    assert_eq!(t, anat_core::tip_pose(&full, &mut d, &q).unwrap());
    // Wrong lengths are errors.
    assert!(cm.rnea(&q_r[..1], &v_r, &a_r, &mut tau_r).is_err());
    assert!(cm.crba(&q_r, &mut [0.0; 3]).is_err());
}

#[test]
fn coupled_mimic_of_a_locked_master_is_locked_with_it() {
    // finger_left locked at 0.02 m: finger_right follows to −0.02 m.
    let u = load(
        "mimic_joint.urdf",
        &gripper(MimicMode::Coupled).lock("finger_left", 0.02),
    )
    .unwrap();
    assert_eq!(u.joint_names(), ["j1"]);
    assert!(u.coupling().is_none());
    let (_, right) = u.link_frame("right").unwrap();
    // finger_right's origin is z = 0.1 in the palm, its axis z.
    assert!((right.trans[2] - (0.1 - 0.02)).abs() < 1e-15, "{right:?}");
}

#[test]
fn a_locked_mimic_joint_needs_no_coupling() {
    for mode in [MimicMode::Independent, MimicMode::Coupled] {
        let u = load("mimic_joint.urdf", &gripper(mode).lock("finger_right", 0.0)).unwrap();
        assert_eq!(u.joint_names(), ["j1", "finger_left"]);
        assert!(u.warnings().is_empty() && u.coupling().is_none());
    }
}

#[test]
fn mimic_mode_names_parse() {
    assert_eq!("coupled".parse::<MimicMode>(), Ok(MimicMode::Coupled));
    assert_eq!(
        "independent".parse::<MimicMode>(),
        Ok(MimicMode::Independent)
    );
    let e = "locked".parse::<MimicMode>().unwrap_err();
    assert!(e.to_string().contains("`locked`") && e.to_string().contains("independent, coupled"));
    // A coupling with every joint independent is the identity.
    let c = Coupling::new(2, &[]).unwrap();
    assert_eq!(c.matrix(), DMatrix::identity(2, 2));
    let _ = MimicLink {
        follower: 1,
        master: 0,
        multiplier: 1.0,
        offset: 0.0,
    };
}

// ---------------------------------------------------------------------------
// Geometry is never read.

const TWO_LINKS: &str = r#"<?xml version="1.0"?>
<robot name="geo">
  <material name="LightGrey"><texture /></material>
  <link name="base">GEOMETRY</link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>GEOMETRY</link>
</robot>"#;

#[test]
fn geometry_that_urdf_rs_refuses_does_not_refuse_the_model() {
    let geometries = [
        // icub's: a mesh without `filename`.
        r#"<visual><geometry><mesh scale="1 1 1"/></geometry></visual>"#,
        r#"<collision name="c"><origin xyz="0 0 bad"/><geometry><box/></geometry></collision>"#,
        r#"<visual/><collision/>"#,
        // romeo's: a top-level material whose texture has no `filename`.
        r#"<visual><material name="grey"><texture/></material></visual>"#,
        // Nested, a comment and a quoted '>' inside.
        r#"<visual><!-- </visual> --><material name="a>b"><color rgba="x"/></material><visual></visual></visual>"#,
    ];
    for g in geometries {
        let text = TWO_LINKS.replace("GEOMETRY", g);
        let u = UrdfModel::from_str_labeled(&text, "geo.urdf", &UrdfOptions::default())
            .unwrap_or_else(|e| panic!("{g}: {e}"));
        assert_eq!(u.joint_names(), ["j1"]);
        assert_eq!(u.bodies[0].inertia.mass, 1.0);
    }
}

#[test]
fn what_anat_reads_is_still_checked_next_to_geometry() {
    let text = TWO_LINKS
        .replace("GEOMETRY", "<visual><geometry><mesh/></geometry></visual>")
        .replace(r#"<mass value="1.0"/>"#, r#"<mass value="1,0"/>"#);
    let e = UrdfModel::from_str_labeled(&text, "geo.urdf", &UrdfOptions::default()).unwrap_err();
    assert!(
        matches!(&e, UrdfError::InvalidValue { element, attribute: "mass value", value, .. }
            if element == "link 'l1' <inertial>" && value.contains("1,0")),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("geo.urdf: "), "{e}");
    // An unterminated geometry element is left to the XML parser, which reports it.
    let cut = TWO_LINKS.replace("GEOMETRY", "<visual><geometry>");
    let e = UrdfModel::from_str_labeled(&cut, "geo.urdf", &UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, UrdfError::Parse { .. }), "{e:?}");
}

// ---------------------------------------------------------------------------
// Coupled mimic joints against Pinocchio (`buildModelFromUrdf(..., mimic=True)`).

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .flat_map(|x| match x.as_array() {
            Some(row) => row.iter().map(|y| y.as_f64().unwrap()).collect(),
            None => vec![x.as_f64().unwrap()],
        })
        .collect()
}

/// max |a − b| ≤ 1e-10 (1 + max |b|).
fn assert_close(what: &str, a: &[f64], b: &[f64]) {
    assert_eq!(a.len(), b.len(), "{what}");
    let scale = 1.0 + b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let err = a
        .iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(
        err <= 1e-10 * scale,
        "{what}: error {err:e} (scale {scale})"
    );
}

#[test]
fn the_coupled_panda_hand_matches_pinocchio_mimic() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text = std::fs::read_to_string(root.join("tests/data/reference/mimic_panda.json")).unwrap();
    let json: serde_json::Value = serde_json::from_str(&text).unwrap();
    let opts = UrdfOptions::default()
        .with_tip(json["tip"].as_str().unwrap())
        .mimic(MimicMode::Coupled);
    let u = UrdfModel::from_file(root.join(json["urdf"].as_str().unwrap()), &opts).unwrap();
    let c = u.coupling().unwrap();
    assert_eq!((c.full_dof(), c.dof()), (9, 8));
    assert_close(
        "G",
        c.matrix().transpose().as_slice(),
        &floats(&json["coupling_matrix"]),
    );
    let mut cm: Coupled<9> = u.build_coupled().unwrap();
    let samples = json["samples"].as_array().unwrap();
    assert!(samples.len() >= 5);
    for s in samples {
        let (q, v, a) = (floats(&s["q"]), floats(&s["v"]), floats(&s["a"]));
        let mut tau = [0.0; 8];
        cm.rnea(&q, &v, &a, &mut tau).unwrap();
        assert_close("rnea", &tau, &floats(&s["tau"]));
        let mut m = [0.0; 64];
        cm.crba(&q, &mut m).unwrap();
        assert_close("crba", &m, &floats(&s["mass_matrix"]));
        let mut ddq = [0.0; 8];
        cm.aba(&q, &v, &floats(&s["tau_fd"]), &mut ddq).unwrap();
        assert_close("aba", &ddq, &floats(&s["ddq"]));
        let pose = cm.tip_pose(&q).unwrap();
        assert_close(
            "tip pose",
            pose.transpose().as_slice(),
            &floats(&s["tip_pose"]),
        );
    }
}
