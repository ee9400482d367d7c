//! The URDF loader on a corpus of broken or unsupported files
//! (`tests/data/bad_urdf/`): every file must give one specific error variant whose
//! message names the file, the element and the offending value, and never panic.
//! Plus positive checks: fixed-joint merging, trees, axis normalisation, DOF.
mod common;
use anat_core::model::BASE;
use anat_core::{
    crba, gravity_torque, rnea, Data, Error, InertiaPolicy, MimicMode, Model, UrdfError, UrdfModel,
    UrdfOptions,
};
use common::*;
use nalgebra::{Matrix3, SVector, Vector3};
use std::path::PathBuf;

fn bad_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/bad_urdf")
}

fn defaults() -> UrdfOptions {
    UrdfOptions::default()
}

fn strict() -> UrdfOptions {
    UrdfOptions::default().inertia(InertiaPolicy::Strict)
}

/// One corpus entry: the file, the options it is loaded with, the variant it must
/// produce (with its fields) and words its message must contain besides the file
/// name.
struct Case {
    file: &'static str,
    opts: fn() -> UrdfOptions,
    variant: fn(&UrdfError) -> bool,
    words: &'static [&'static str],
}

macro_rules! case {
    ($file:literal, $opts:expr, $pat:pat $(if $guard:expr)?, [$($w:literal),* $(,)?]) => {
        Case {
            file: $file,
            opts: $opts,
            variant: |e| matches!(e, $pat $(if $guard)?),
            words: &[$($w),*],
        }
    };
}

fn cases() -> Vec<Case> {
    use UrdfError as U;
    vec![
        // Graph structure.
        case!("missing_parent_link.urdf", defaults,
            U::MissingLink { role: "parent", joint, link, .. } if joint == "j2" && link == "ghost",
            ["joint 'j2'", "parent link 'ghost'", "does not exist"]),
        case!("missing_child_link.urdf", defaults,
            U::MissingLink { role: "child", joint, link, .. } if joint == "j2" && link == "phantom",
            ["joint 'j2'", "child link 'phantom'", "does not exist"]),
        case!("cycle.urdf", defaults,
            U::Cycle { link, .. } if link == "a",
            ["cycle", "link 'a'"]),
        case!("cycle_detached.urdf", defaults,
            U::Cycle { link, .. } if link == "x",
            ["cycle", "link 'x'"]),
        case!("two_roots.urdf", defaults,
            U::Roots { count: 2, roots, .. } if roots == "base, island",
            ["exactly one root", "found 2", "base", "island"]),
        case!("two_parents.urdf", defaults,
            U::TwoParents { link, first, second, .. } if link == "l2" && first == "j2" && second == "j3",
            ["link 'l2'", "two joints", "'j2'", "'j3'"]),
        case!("duplicate_link.urdf", defaults,
            U::Duplicate { element: "link", name, .. } if name == "l1",
            ["duplicate link name", "'l1'"]),
        case!("duplicate_joint.urdf", defaults,
            U::Duplicate { element: "joint", name, .. } if name == "j1",
            ["duplicate joint name", "'j1'"]),
        // Numbers.
        case!("bad_number_origin.urdf", defaults,
            U::InvalidValue { element, attribute: "origin xyz", value, .. }
                if element == "joint 'j2'" && value.contains("0 abc 1"),
            ["joint 'j2'", "origin xyz", "0 abc 1", "3 numbers"]),
        case!("units_in_vector.urdf", defaults,
            U::InvalidValue { element, attribute: "origin xyz", value, .. }
                if element == "joint 'j2'" && value.contains("0 0 0.3 m"),
            ["joint 'j2'", "origin xyz", "0 0 0.3 m", "3 numbers"]),
        case!("short_origin.urdf", defaults,
            U::InvalidValue { element, attribute: "origin rpy", value, .. }
                if element == "joint 'j2'" && value.contains("0 1"),
            ["joint 'j2'", "origin rpy", "\"0 1\"", "3 numbers"]),
        case!("bad_mass_number.urdf", defaults,
            U::InvalidValue { element, attribute: "mass value", value, .. }
                if element == "link 'l1' <inertial>" && value.contains("1,5"),
            ["link 'l1' <inertial>", "mass value", "1,5", "a number"]),
        case!("nan_origin.urdf", defaults,
            U::InvalidValue { element, attribute: "origin xyz", value, .. }
                if element == "joint 'j2'" && value.contains("NaN"),
            ["joint 'j2'", "origin xyz", "NaN", "finite"]),
        case!("inf_inertial_rpy.urdf", defaults,
            U::InvalidValue { element, attribute: "origin rpy", value, .. }
                if element == "link 'l2' <inertial>" && value.contains("inf"),
            ["link 'l2' <inertial>", "origin rpy", "inf", "finite"]),
        case!("nan_mass.urdf", defaults,
            U::InvalidValue { element, attribute: "mass value", value, .. }
                if element == "link 'l2' <inertial>" && value == "NaN",
            ["link 'l2' <inertial>", "mass value", "NaN", "finite"]),
        case!("negative_mass.urdf", defaults,
            U::InvalidValue { element, attribute: "mass value", value, .. }
                if element == "link 'l2' <inertial>" && value == "-2.5",
            ["link 'l2' <inertial>", "mass value", "-2.5", ">= 0"]),
        case!("nan_inertia.urdf", defaults,
            U::InvalidValue { element, attribute: "inertia", value, .. }
                if element == "link 'l1' <inertial>" && value == "NaN",
            ["link 'l1' <inertial>", "inertia", "NaN", "finite"]),
        // Inconsistent inertias load by default (with a warning); `strict` refuses.
        case!("non_psd_inertia.urdf", strict,
            U::InvalidValue { element, attribute: "inertia", reason, .. }
                if element == "link 'l2' <inertial>" && reason.contains("positive semi-definite"),
            ["link 'l2' <inertial>", "inertia", "eigenvalue -4", "not positive semi-definite"]),
        case!("triangle_inertia.urdf", strict,
            U::InvalidValue { element, attribute: "inertia", reason, .. }
                if element == "link 'l2' <inertial>" && reason.contains("triangle"),
            ["link 'l2' <inertial>", "inertia", "principal moment 5e-2", "triangle inequality"]),
        case!("zero_axis.urdf", defaults,
            U::InvalidValue { element, attribute: "axis xyz", .. } if element == "joint 'j2'",
            ["joint 'j2'", "axis xyz", "[0.0, 0.0, 0.0]", "non-zero"]),
        // Joints.
        case!("unknown_joint_type.urdf", defaults,
            U::UnsupportedJoint { joint, kind, .. } if joint == "j2" && kind == "hinge",
            ["joint 'j2'", "`hinge`", "supported: revolute"]),
        case!("floating_joint.urdf", defaults,
            U::UnsupportedJoint { joint, kind, .. } if joint == "j1" && kind == "floating",
            ["joint 'j1'", "`floating`"]),
        case!("planar_joint.urdf", defaults,
            U::UnsupportedJoint { joint, kind, .. } if joint == "j2" && kind == "planar",
            ["joint 'j2'", "`planar`"]),
        case!("mimic_unknown_joint.urdf", || UrdfOptions::default().with_tip("tcp").mimic(MimicMode::Coupled),
            U::Mimic { joint, mimicked, .. } if joint == "finger_right" && mimicked == "finger_ghost",
            ["joint 'finger_right'", "mimics 'finger_ghost'", "does not exist"]),
        case!("mimic_cycle.urdf", || UrdfOptions::default().with_tip("tcp").mimic(MimicMode::Coupled),
            U::Mimic { joint, mimicked, reason, .. }
                if reason.contains("cycle") && joint == "finger_left" && mimicked == "finger_right",
            ["joint 'finger_left'", "mimics 'finger_right'", "cycle"]),
        case!("lower_above_upper.urdf", defaults,
            U::InvalidValue { element, attribute: "limit lower", value, .. }
                if element == "joint 'j2'" && value == "1.5",
            ["joint 'j2'", "limit lower", "1.5", "above the upper limit"]),
        case!("negative_damping.urdf", defaults,
            U::InvalidValue { element, attribute: "dynamics damping", value, .. }
                if element == "joint 'j2'" && value == "-0.3",
            ["joint 'j2'", "dynamics damping", "-0.3", ">= 0"]),
        case!("negative_effort.urdf", defaults,
            U::InvalidValue { element, attribute: "limit effort", value, .. }
                if element == "joint 'j1'" && value == "-10",
            ["joint 'j1'", "limit effort", "-10", ">= 0"]),
        // Malformed XML.
        case!("truncated.urdf", defaults,
            U::Parse { message, .. } if message.contains("truncated"),
            ["malformed URDF", "truncated"]),
        case!("truncated_tail.urdf", defaults,
            U::Parse { message, .. } if message.contains("truncated"),
            ["malformed URDF", "truncated"]),
        case!("empty.urdf", defaults,
            U::Parse { message, .. } if message.contains("empty"),
            ["malformed URDF", "empty"]),
    ]
}

/// Cases on valid files made invalid by the options (not corpus files of their own).
fn option_cases() -> Vec<Case> {
    use UrdfError as U;
    vec![
        case!("../good_urdf/several_leaves.urdf", || UrdfOptions::default().with_tip("hand_middle"),
            U::UnknownTip { tip, .. } if tip == "hand_middle",
            ["tip link 'hand_middle'", "does not exist"]),
        case!("mimic_joint.urdf", || UrdfOptions::default().with_tip("tcp").lock("finger_center", 0.0),
            U::BadLock { joint, reason: "no such joint", known, .. }
                if joint == "finger_center" && known == "j1, finger_left, finger_right",
            ["cannot lock joint 'finger_center'", "no such joint", "j1, finger_left, finger_right"]),
        case!("mimic_joint.urdf", || UrdfOptions::default().with_tip("tcp").lock("tcp_joint", 0.0),
            U::BadLock { joint, known, .. } if joint == "tcp_joint" && known == "j1, finger_left, finger_right",
            ["cannot lock joint 'tcp_joint'", "not a revolute", "j1, finger_left, finger_right"]),
        case!("mimic_joint.urdf", || UrdfOptions::default().with_tip("tcp").lock("finger_right", f64::NAN),
            U::BadLock { joint, .. } if joint == "finger_right",
            ["cannot lock joint 'finger_right'", "not finite"]),
        case!("mimic_joint.urdf", || {
                let mut o = UrdfOptions::default().with_tip("tcp").lock("finger_right", 0.0);
                o.gravity = [0.0, f64::INFINITY, 0.0];
                o
            },
            U::InvalidValue { element, attribute: "gravity", .. } if element == "options",
            ["options", "gravity", "inf", "finite"]),
    ]
}

fn run(cases: &[Case]) -> Vec<String> {
    let mut failures = Vec::new();
    for c in cases {
        let path = bad_dir().join(c.file);
        // No catch_unwind: a panic in the loader fails the test.
        match UrdfModel::from_file(&path, &(c.opts)()) {
            Ok(m) => failures.push(format!(
                "{}: loaded ({} DOF) instead of failing",
                c.file,
                m.dof()
            )),
            Err(e) => {
                let msg = e.to_string();
                if !(c.variant)(&e) {
                    failures.push(format!("{}: wrong variant or fields: {e:?}", c.file));
                }
                for w in [c.file].iter().chain(c.words) {
                    if !msg.contains(w) {
                        failures.push(format!("{}: message lacks `{w}`: {msg}", c.file));
                    }
                }
                // A caught parser panic would surface as this generic message.
                if msg.contains("parser failed") {
                    failures.push(format!("{}: the parser panicked: {msg}", c.file));
                }
            }
        }
    }
    failures
}

#[test]
fn every_corpus_file_fails_with_its_specific_error() {
    let failures = run(&cases());
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn options_fail_with_their_specific_error() {
    let failures = run(&option_cases());
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

#[test]
fn corpus_and_case_table_agree() {
    let mut on_disk: Vec<String> = std::fs::read_dir(bad_dir())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|f| f.ends_with(".urdf"))
        .collect();
    on_disk.sort();
    // A file valid with default options is listed with the options that break it.
    let mut listed: Vec<String> = cases()
        .iter()
        .chain(option_cases().iter())
        .map(|c| c.file.to_string())
        // Cases on files of the valid corpus (`../good_urdf/`) live there.
        .filter(|f| !f.starts_with("../"))
        .collect();
    listed.sort();
    listed.dedup();
    assert_eq!(on_disk, listed, "every corpus file needs exactly one case");
    assert!(on_disk.len() >= 18);
}

#[test]
fn the_same_errors_come_through_model_from_urdf() {
    let path = bad_dir().join("two_parents.urdf");
    let e = Model::<2>::from_urdf_file(&path, &UrdfOptions::default()).unwrap_err();
    assert!(
        matches!(&e, Error::Urdf(UrdfError::TwoParents { link, .. }) if link == "l2"),
        "{e:?}"
    );
    assert!(e.to_string().contains("two_parents.urdf"), "{e}");
    let text = std::fs::read_to_string(bad_dir().join("nan_mass.urdf")).unwrap();
    let e = Model::<2>::from_urdf_str(&text, &UrdfOptions::default()).unwrap_err();
    assert!(
        matches!(
            &e,
            Error::Urdf(UrdfError::InvalidValue {
                attribute: "mass value",
                ..
            })
        ),
        "{e:?}"
    );
    assert!(e.to_string().starts_with("<string>: link 'l2'"), "{e}");
    let e =
        UrdfModel::from_str_labeled(&text, "my_robot.urdf", &UrdfOptions::default()).unwrap_err();
    assert!(e.to_string().starts_with("my_robot.urdf: "), "{e}");
}

#[test]
fn a_missing_file_is_an_io_error_naming_the_path() {
    let path = bad_dir().join("no_such_robot.urdf");
    let e = UrdfModel::from_file(&path, &UrdfOptions::default()).unwrap_err();
    match &e {
        UrdfError::Io { file, message } => {
            assert_eq!(file, &path.display().to_string());
            assert!(!message.is_empty());
        }
        other => panic!("expected Io, got {other:?}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains(&path.display().to_string()) && msg.contains("cannot read"),
        "{msg}"
    );
    let e = Model::<3>::from_urdf_file(&path, &UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Urdf(UrdfError::Io { .. })), "{e:?}");
}

#[test]
fn a_directory_is_an_io_error_too() {
    let e = UrdfModel::from_file(bad_dir(), &UrdfOptions::default()).unwrap_err();
    assert!(matches!(e, UrdfError::Io { .. }), "{e:?}");
}

#[test]
fn a_mimic_joint_loads_once_it_is_locked() {
    let opts = UrdfOptions::default()
        .with_tip("tcp")
        .lock("finger_right", 0.02);
    let u = UrdfModel::from_file(bad_dir().join("mimic_joint.urdf"), &opts).unwrap();
    assert_eq!(u.joint_names(), ["j1", "finger_left"]);
    let m: Model<2> = u.build().unwrap();
    assert_eq!(m.parents(), &[BASE, 0]);
    assert_eq!(m.tip().unwrap().name.as_str(), "tcp");
    // The locked finger's 1 kg is carried by the palm.
    assert!((m.inertias()[0].mass - 2.0).abs() < 1e-15);
    assert!((m.total_mass() - 3.0).abs() < 1e-15);
}

// ---------------------------------------------------------------------------
// Fixed-joint merging.

const LINK_INERTIA: &str = r#"<inertial><origin xyz="0.02 -0.01 0.15" rpy="0 0 0"/><mass value="1.2"/>
      <inertia ixx="0.011" ixy="0.001" ixz="-0.0005" iyy="0.009" iyz="0.0008" izz="0.004"/></inertial>"#;
const WELD_XYZ: [f64; 3] = [0.3, 0.1, -0.05];
const WELD_RPY: [f64; 3] = [0.4, -0.2, 0.7];
const HEAVY_MASS: f64 = 5.0;
const HEAVY_COM: [f64; 3] = [0.05, 0.02, 0.1];
const HEAVY_RPY: [f64; 3] = [0.3, 0.5, -0.2];
/// ixx ixy ixz iyy iyz izz of the heavy link, in its (rotated) inertial frame.
const HEAVY_I: [f64; 6] = [0.08, 0.004, -0.002, 0.06, 0.003, 0.05];

fn v3(a: [f64; 3]) -> String {
    format!("{} {} {}", a[0], a[1], a[2])
}

/// base --j1 (rev y)--> l1 --j2 (rev x)--> l2 ==weld==> heavy, the weld being
/// `weld` (a joint element body without the closing tag).
fn welded_robot(weld: &str, l2_inertial: &str, with_heavy: bool) -> String {
    let heavy = if with_heavy {
        format!(
            r#"{weld}<parent link="l2"/><child link="heavy"/><origin xyz="{}" rpy="{}"/></joint>
  <link name="heavy"><inertial><origin xyz="{}" rpy="{}"/><mass value="{HEAVY_MASS}"/>
      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial></link>"#,
            v3(WELD_XYZ),
            v3(WELD_RPY),
            v3(HEAVY_COM),
            v3(HEAVY_RPY),
            HEAVY_I[0],
            HEAVY_I[1],
            HEAVY_I[2],
            HEAVY_I[3],
            HEAVY_I[4],
            HEAVY_I[5]
        )
    } else {
        String::new()
    };
    format!(
        r#"<?xml version="1.0"?>
<robot name="welded">
  <link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <link name="l1">{LINK_INERTIA}</link>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/>
    <origin xyz="0.05 0 0.3" rpy="0.1 0 0"/><axis xyz="1 0 0"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>
  <link name="l2">{l2_inertial}</link>
  {heavy}
</robot>"#
    )
}

fn rpy_matrix(rpy: [f64; 3]) -> Matrix3<f64> {
    // URDF: R = Rz(yaw) Ry(pitch) Rx(roll), written out independently of Se3.
    let (sr, cr) = rpy[0].sin_cos();
    let (sp, cp) = rpy[1].sin_cos();
    let (sy, cy) = rpy[2].sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    rz * ry * rx
}

fn sym(i: [f64; 6]) -> Matrix3<f64> {
    Matrix3::new(i[0], i[1], i[2], i[1], i[3], i[4], i[2], i[4], i[5])
}

/// l2's own inertia and the heavy link, lumped by hand: (mass, COM in l2, inertia
/// about that COM in l2 axes).
fn lumped_by_hand() -> (f64, Vector3<f64>, Matrix3<f64>) {
    let (m2, c2, i2) = (
        0.7,
        Vector3::new(0.0, 0.03, 0.1),
        sym([0.004, 0.0, 0.0, 0.005, 0.0, 0.003]),
    );
    let rw = rpy_matrix(WELD_RPY);
    let ch = Vector3::from(WELD_XYZ) + rw * Vector3::from(HEAVY_COM);
    let r = rw * rpy_matrix(HEAVY_RPY);
    let ih = r * sym(HEAVY_I) * r.transpose();
    let m = m2 + HEAVY_MASS;
    let c = (c2 * m2 + ch * HEAVY_MASS) / m;
    let shift =
        |mk: f64, d: Vector3<f64>| (Matrix3::identity() * d.dot(&d) - d * d.transpose()) * mk;
    let i = i2 + shift(m2, c2 - c) + ih + shift(HEAVY_MASS, ch - c);
    (m, c, i)
}

const L2_OWN: &str = r#"<inertial><origin xyz="0 0.03 0.1" rpy="0 0 0"/><mass value="0.7"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.003"/></inertial>"#;

#[test]
fn fixed_joint_merging_lumps_inertia_correctly() {
    let opts = UrdfOptions::default().with_tip("l2");
    let fixed = welded_robot(r#"<joint name="weld" type="fixed">"#, L2_OWN, true);
    let (m, c, i) = lumped_by_hand();
    let merged_inertial = format!(
        r#"<inertial><origin xyz="{} {} {}" rpy="0 0 0"/><mass value="{m}"/>
      <inertia ixx="{}" ixy="{}" ixz="{}" iyy="{}" iyz="{}" izz="{}"/></inertial>"#,
        c.x,
        c.y,
        c.z,
        i[(0, 0)],
        i[(0, 1)],
        i[(0, 2)],
        i[(1, 1)],
        i[(1, 2)],
        i[(2, 2)]
    );
    let by_hand = welded_robot("", &merged_inertial, false);
    let locked = welded_robot(
        r#"<joint name="weld" type="revolute"><axis xyz="0.3 -0.4 0.5"/><limit lower="-1" upper="1" effort="1" velocity="1"/>"#,
        L2_OWN,
        true,
    );
    let m_fixed = Model::<2>::from_urdf_str(&fixed, &opts).unwrap();
    let m_hand = Model::<2>::from_urdf_str(&by_hand, &opts).unwrap();
    let m_locked = Model::<2>::from_urdf_str(&locked, &opts.clone().lock("weld", 0.0)).unwrap();
    // The revolute weld is a third joint until it is locked.
    assert!(matches!(
        Model::<2>::from_urdf_str(&locked, &opts),
        Err(Error::DofMismatch {
            expected: 2,
            got: 3
        })
    ));

    // The lumped body itself.
    let y = &m_fixed.inertias()[1];
    assert!((y.mass - m).abs() < 1e-14, "mass {} vs {m}", y.mass);
    assert!((y.com - c).norm() < 1e-14, "com {} vs {c}", y.com);
    assert!(
        (y.rot_inertia - i).norm() < 1e-14,
        "inertia {} vs {i}",
        y.rot_inertia
    );
    assert_eq!(m_fixed.inertias()[0], m_hand.inertias()[0]);

    let mut r = rng(77);
    let mut d = [
        Data::new(&m_fixed),
        Data::new(&m_hand),
        Data::new(&m_locked),
    ];
    for _ in 0..50 {
        let q: SVector<f64, 2> = randn(&mut r);
        let v: SVector<f64, 2> = randn(&mut r);
        let a: SVector<f64, 2> = randn(&mut r);
        let g = gravity_torque(&m_fixed, &mut d[0], &q).clone_owned();
        let mm = crba(&m_fixed, &mut d[0], &q).clone_owned();
        let tau = rnea(&m_fixed, &mut d[0], &q, &v, &a).clone_owned();
        assert!(g.norm() > 1.0, "gravity should matter here: {g}");
        for (k, other) in [(1, &m_hand), (2, &m_locked)] {
            let e = [
                rel_err(&g, gravity_torque(other, &mut d[k], &q)),
                rel_err(&mm, crba(other, &mut d[k], &q)),
                rel_err(&tau, rnea(other, &mut d[k], &q, &v, &a)),
            ];
            assert!(
                e.iter().all(|&e| e < 1e-12),
                "model {k}: gravity/crba/rnea relative errors {e:?}"
            );
        }
    }
}

// ---------------------------------------------------------------------------
// Trees, axes, DOF.

/// base → torso → chest, then a left arm (shoulder, fixed flange, elbow) and a
/// right arm (shoulder, elbow), declared interleaved.
const TREE: &str = r#"<?xml version="1.0"?>
<robot name="tree">
  <link name="base"/>
  <link name="chest"><inertial><origin xyz="0 0 0.1" rpy="0 0 0"/><mass value="3"/><inertia ixx="0.03" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.02"/></inertial></link>
  <joint name="torso" type="continuous"><parent link="base"/><child link="chest"/><origin xyz="0 0 0.5" rpy="0 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="l_shoulder" type="revolute"><parent link="chest"/><child link="l_upper"/><origin xyz="0 0.2 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <joint name="r_shoulder" type="revolute"><parent link="chest"/><child link="r_upper"/><origin xyz="0 -0.2 0.3" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l_upper"><inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  <link name="r_upper"><inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.002"/></inertial></link>
  <joint name="l_flange" type="fixed"><parent link="l_upper"/><child link="l_plate"/><origin xyz="0 0 -0.2" rpy="0 0.3 0"/></joint>
  <link name="l_plate"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="0.2"/><inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial></link>
  <joint name="r_elbow" type="revolute"><parent link="r_upper"/><child link="r_fore"/><origin xyz="0 0 -0.25" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <joint name="l_elbow" type="revolute"><parent link="l_plate"/><child link="l_fore"/><origin xyz="0 0 -0.05" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-2" upper="2" effort="20" velocity="2"/></joint>
  <link name="l_fore"><inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/></inertial></link>
  <link name="r_fore"><inertial><origin xyz="0 0 -0.1" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0.004" ixy="0" ixz="0" iyy="0.004" iyz="0" izz="0.001"/></inertial></link>
  <joint name="l_tool" type="fixed"><parent link="l_fore"/><child link="l_hand"/><origin xyz="0 0 -0.2" rpy="0 0 0"/></joint>
  <link name="l_hand"/>
</robot>"#;

#[test]
fn a_tree_loads_depth_first_with_the_expected_parents() {
    let opts = UrdfOptions::default().with_tip("l_hand");
    let u = UrdfModel::from_str_labeled(TREE, "tree.urdf", &opts).unwrap();
    assert_eq!(u.dof(), 5);
    // Depth-first, children in declaration order of their joints.
    assert_eq!(
        u.joint_names(),
        ["torso", "l_shoulder", "l_elbow", "r_shoulder", "r_elbow"]
    );
    let m: Model<5> = u.build().unwrap();
    assert_eq!(m.parents(), &[BASE, 0, 1, 0, 3]);
    assert_eq!(
        (0..5).map(|i| m.subtree_end(i)).collect::<Vec<_>>(),
        [5, 3, 3, 5, 5]
    );
    assert_eq!(
        (0..5).map(|i| m.supports_tip(i)).collect::<Vec<_>>(),
        [true, true, true, false, false]
    );
    assert_eq!(m.tip().unwrap().body, 2);
    // The flange plate (0.2 kg) rides on the left upper arm.
    assert!((m.inertias()[1].mass - 1.2).abs() < 1e-15);
    assert!((m.total_mass() - 6.2).abs() < 1e-14);
    // Without a tip the tree (leaves l_hand, r_fore) loads tipless: the tip
    // kinematics are a typed error, the frame kinematics work.
    let u = UrdfModel::from_str_labeled(TREE, "tree.urdf", &UrdfOptions::default()).unwrap();
    assert!(u.tip.is_none());
    let m: Model<5> = u.build().unwrap();
    assert!(m.tip().is_none());
    let mut d = Data::new(&m);
    let e = anat_core::tip_pose(&m, &mut d, &SVector::zeros()).unwrap_err();
    assert!(
        matches!(&e, Error::NoTip { robot } if robot.as_str() == m.robot_name()),
        "{e:?}"
    );
    let hand = u.frame("l_hand").unwrap();
    assert_eq!(hand.body, 2);
    let e = u.frame("l_hnad").unwrap_err();
    assert!(
        matches!(&e, UrdfError::UnknownLink { link, file, .. } if link == "l_hnad" && file == "tree.urdf"),
        "{e:?}"
    );
    assert!(
        e.to_string().contains("l_hnad") && e.to_string().contains("tree.urdf"),
        "{e}"
    );
    // The tree loads with a tip chosen.
    let m = Model::<3>::from_urdf_file(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/good_urdf/several_leaves.urdf"),
        &UrdfOptions::default().with_tip("camera"),
    )
    .unwrap();
    assert_eq!(m.parents(), &[BASE, 0, 0]);
    assert_eq!(m.tip().unwrap().body, 0);
}

#[test]
fn a_non_unit_axis_is_normalised() {
    let robot = |a1: &str, a2: &str| {
        format!(
            r#"<robot name="axes"><link name="base"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="{a1}"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="l1"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j2" type="prismatic"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0" rpy="0 0 0"/><axis xyz="{a2}"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
  <link name="l2"><inertial><origin xyz="0.1 0 0" rpy="0 0 0"/><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
</robot>"#
        )
    };
    let scaled =
        Model::<2>::from_urdf_str(&robot("0 0 2.5", "3 4 0"), &UrdfOptions::default()).unwrap();
    let unit =
        Model::<2>::from_urdf_str(&robot("0 0 1", "0.6 0.8 0"), &UrdfOptions::default()).unwrap();
    let a = scaled.joints()[0].axis();
    let b = scaled.joints()[1].axis();
    assert!((a - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-15, "{a}");
    assert!((b - Vector3::new(0.6, 0.8, 0.0)).norm() < 1e-15, "{b}");
    assert!(!scaled.joints()[1].is_revolute());
    let (mut d1, mut d2) = (Data::new(&scaled), Data::new(&unit));
    let mut r = rng(5);
    for _ in 0..20 {
        let q: SVector<f64, 2> = randn(&mut r);
        let p1 = anat_core::tip_position(&scaled, &mut d1, &q).unwrap();
        let p2 = anat_core::tip_position(&unit, &mut d2, &q).unwrap();
        assert!((p1 - p2).norm() < 1e-14);
        let m1 = crba(&scaled, &mut d1, &q).clone_owned();
        assert!(rel_err(&m1, crba(&unit, &mut d2, &q)) < 1e-14);
    }
}

#[test]
fn the_wrong_dof_is_a_dof_mismatch() {
    let anat = anat_core::robots::ANAT_URDF;
    let locked = anat_core::robots::anat_options(0.0, 0.0);
    assert!(matches!(
        Model::<7>::from_urdf_str(anat, &locked),
        Err(Error::DofMismatch {
            expected: 7,
            got: 5
        })
    ));
    assert!(matches!(
        Model::<5>::from_urdf_str(anat, &UrdfOptions::default().with_tip("tool")),
        Err(Error::DofMismatch {
            expected: 5,
            got: 7
        })
    ));
    assert!(Model::<7>::from_urdf_str(anat, &UrdfOptions::default().with_tip("tool")).is_ok());
    let panda = repo().join("tests/data/urdf/panda.urdf");
    let opts = UrdfOptions::default()
        .with_tip("panda_hand_tcp")
        .lock("panda_finger_joint1", 0.0)
        .lock("panda_finger_joint2", 0.0);
    let e = Model::<6>::from_urdf_file(&panda, &opts).unwrap_err();
    assert_eq!(
        e,
        Error::DofMismatch {
            expected: 6,
            got: 7
        }
    );
    assert!(e.to_string().contains("7 active joints") && e.to_string().contains("6-DOF"));
    assert!(Model::<7>::from_urdf_file(&panda, &opts).is_ok());
}

/// A two-joint arm whose drives are declared as Drake writes them.
fn drive_urdf(rotor: &str, gear: &str, prefix_declared: bool) -> String {
    let ns = if prefix_declared {
        r#" xmlns:drake="http://drake.mit.edu""#
    } else {
        ""
    };
    format!(
        r#"<robot name="two"{ns}>
  <link name="base"/>
  <link name="l1"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><origin xyz="0.1 0 0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0.2 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="10" velocity="5"/></joint>
  <transmission name="t2"><type>transmission_interface/SimpleTransmission</type>
    <joint name="j2"><hardwareInterface>EffortJointInterface</hardwareInterface></joint>
    <actuator name="m2"><drake:rotor_inertia value="{rotor}"/><drake:gear_ratio value="{gear}"/></actuator>
  </transmission>
</robot>"#
    )
}

#[test]
fn drives_declared_in_the_urdf_give_the_armature() {
    let u = UrdfModel::from_str_labeled(&drive_urdf("5e-6", "100", true), "two.urdf", &defaults())
        .unwrap();
    // N² J = 100² × 5e-6 kg·m², by hand.
    assert_eq!(u.armature, vec![0.0, 0.05]);
    let m = u.build::<2>().unwrap();
    let q = SVector::<f64, 2>::new(0.3, -0.2);
    let b_with = crba(&m, &mut Data::new(&m), &q).clone_owned();
    let plain = UrdfModel::from_str_labeled(&drive_urdf("0", "1", true), "two.urdf", &defaults())
        .unwrap()
        .build::<2>()
        .unwrap();
    let b_without = crba(&plain, &mut Data::new(&plain), &q).clone_owned();
    // Armature adds to the diagonal only.
    let d = b_with - b_without;
    assert!((d[(1, 1)] - 0.05).abs() < 1e-15 && d[(0, 0)].abs() < 1e-15 && d[(0, 1)].abs() < 1e-15);
    // An option overrides the file.
    let o = UrdfModel::from_str_labeled(
        &drive_urdf("5e-6", "100", true),
        "two.urdf",
        &UrdfOptions::default().armature("j2", 0.01),
    )
    .unwrap();
    assert_eq!(o.armature, vec![0.0, 0.01]);
    // A locked joint's drive is ignored.
    let l = UrdfModel::from_str_labeled(
        &drive_urdf("5e-6", "100", true),
        "two.urdf",
        &UrdfOptions::default().lock("j2", 0.0),
    )
    .unwrap();
    assert_eq!(l.armature, vec![0.0]);
}

#[test]
fn bad_drive_declarations_name_the_transmission() {
    let e = UrdfModel::from_str_labeled(&drive_urdf("-1", "100", true), "two.urdf", &defaults())
        .unwrap_err();
    assert!(
        matches!(&e, UrdfError::InvalidValue { element, attribute: "rotor_inertia value", .. } if element == "transmission 't2'"),
        "{e}"
    );
    assert!(
        e.to_string().contains("two.urdf") && e.to_string().contains("-1"),
        "{e}"
    );
    let e = UrdfModel::from_str_labeled(&drive_urdf("5e-6", "zero", true), "two.urdf", &defaults())
        .unwrap_err();
    assert!(
        e.to_string().contains("gear_ratio value") && e.to_string().contains("\"zero\""),
        "{e}"
    );
    // An undeclared `drake:` prefix is refused, never silently dropped.
    let e = UrdfModel::from_str_labeled(&drive_urdf("5e-6", "100", false), "two.urdf", &defaults());
    match e {
        Err(e) => assert!(e.to_string().contains("xmlns:drake"), "{e}"),
        Ok(u) => assert_eq!(u.armature, vec![0.0, 0.05], "read without the declaration"),
    }
}
