//! The URDF writer: a model written and read back by anat-core's loader has
//! the same parameters π (inertial, friction, armature), kinematics and limits.

use anat_core::kinematics::tip_pose;
use anat_core::regressor::{param_count, Params};
use anat_core::{Data, Model, UrdfModel, UrdfOptions};
use anat_ident::to_urdf;
use nalgebra::SVector;
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn pi<const N: usize>(m: &Model<N>) -> Vec<f64> {
    let mut v = vec![0.0; param_count(N)];
    Params::from_model(m).write_to(&mut v).unwrap();
    v
}

fn round_trip<const N: usize>(m: &Model<N>) -> Model<N> {
    let text = to_urdf(m, "round trip -- test");
    let back = UrdfModel::from_str_labeled(&text, "written.urdf", &UrdfOptions::default())
        .unwrap_or_else(|e| panic!("{e}\n{text}"));
    assert_eq!(
        back.tip.as_ref().unwrap().name.as_str(),
        m.tip().unwrap().name.as_str()
    );
    back.build::<N>().unwrap()
}

fn check<const N: usize>(m: &Model<N>) {
    let b = round_trip(m);
    let (p, q) = (pi(m), pi(&b));
    // Non-trivial: inertia products, friction and armature are all present.
    assert!(p.iter().filter(|x| **x != 0.0).count() > 8 * N, "{p:?}");
    for (k, (x, y)) in p.iter().zip(&q).enumerate() {
        assert!(
            (x - y).abs() <= 1e-12 * x.abs().max(1.0),
            "parameter {} ({}): {x} vs {y}",
            k + 1,
            anat_ident::param_name(N, k)
        );
    }
    assert_eq!(m.joint_names(), b.joint_names());
    assert_eq!(m.parents(), b.parents());
    assert_eq!(m.limits(), b.limits());
    let (mut d1, mut d2) = (Data::new(m), Data::new(&b));
    let mut rng = anat_core::rng::SplitMix64::new(3);
    for _ in 0..20 {
        let q = SVector::<f64, N>::from_fn(|_, _| rng.uniform() * 2.0 - 1.0);
        let (t1, t2) = (
            tip_pose(m, &mut d1, &q).unwrap(),
            tip_pose(&b, &mut d2, &q).unwrap(),
        );
        assert!((t1 - t2).norm() < 1e-12, "{t1} vs {t2}");
    }
}

#[test]
fn the_perturbed_anat_with_lumped_tool_round_trips() {
    // Joints 6 and 7 locked away from zero: their links (and the tool's) are
    // lumped into body 5, which the writer writes on joint 5's link.
    let opts = UrdfOptions::default()
        .with_tip("tool")
        .lock("joint6", 0.3)
        .lock("joint7", -0.2);
    let m: Model<5> =
        UrdfModel::from_file(repo().join("tests/data/urdf/anat_perturbed.urdf"), &opts)
            .unwrap()
            .build()
            .unwrap();
    assert!(m.armature().iter().all(|a| *a > 0.0));
    check(&m);
}

#[test]
fn the_panda_round_trips() {
    let opts = UrdfOptions::default()
        .with_tip("panda_hand_tcp")
        .lock("panda_finger_joint1", 0.01)
        .lock("panda_finger_joint2", 0.02)
        .armature("panda_joint3", 0.1);
    let m = Model::<7>::from_urdf_file(repo().join("tests/data/urdf/panda.urdf"), &opts).unwrap();
    let m = m
        .with_armature(SVector::from_fn(|i, _| 0.01 * (i + 1) as f64))
        .unwrap();
    check(&m);
}

#[test]
fn the_written_urdf_carries_the_experiment() {
    // The embedded ANAT (joints 6, 7 locked at 0.3 and -0.2, the paper's rest
    // and gains by its name), written and read back with no option: the same
    // tip, locks, rest posture and gains, now stated in the file.
    let m = Model::<5>::anat_locked(0.3, -0.2).unwrap();
    let text = to_urdf(&m, "experiment");
    assert!(text.contains("<anat:experiment tip=\"tool\""), "{text}");
    let b: Model<5> = UrdfModel::from_str_labeled(&text, "written.urdf", &UrdfOptions::default())
        .unwrap()
        .build()
        .unwrap();
    assert_eq!(b.tip().unwrap().name.as_str(), "tool");
    assert_eq!(b.locked_position("joint6"), Some(0.3));
    assert_eq!(b.locked_position("joint7"), Some(-0.2));
    assert_eq!(
        b.setup().rest.unwrap().as_slice(),
        &[0.0, 0.4, 0.5, 0.5, 0.4]
    );
    let g = b.setup().gains.clone().unwrap();
    assert_eq!(g.kp.as_slice(), &[100.0, 35.0, 20.0, 25.0, 20.0]);
    assert_eq!(g.kd.as_slice(), &[100.0, 1.85, 2.0, 4.0, 4.0]);
    // Written again from what was read: the same element.
    let again = to_urdf(&b, "experiment");
    let el = |t: &str| {
        let a = t.find("<anat:experiment").unwrap();
        t[a..t.find("</anat:experiment>").unwrap()].to_string()
    };
    assert_eq!(el(&text), el(&again));
    // The whole robot's URDF as a plant: locking the recorded joints gives the
    // written model's inertias back (the writer lumped exactly those).
    let mut opts = UrdfOptions::default().with_tip("tool");
    for (j, p) in &b.setup().locked {
        opts = opts.lock(j, *p);
    }
    let whole: Model<5> = Model::from_urdf_str(anat_core::robots::ANAT_URDF, &opts).unwrap();
    for (x, y) in pi(&whole).iter().zip(pi(&b).iter()).take(50) {
        assert!((x - y).abs() <= 1e-12 * x.abs().max(1.0), "{x} vs {y}");
    }
}
