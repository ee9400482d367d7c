//! Kinematics: eq. (5), Pinocchio fixtures, finite differences.
mod common;
use anat_core::robots::anat_eq5;
use anat_core::{jacobian, jdot_qdot, tip_pose, tip_position, Data, Model};
use common::*;
use nalgebra::{SMatrix, SVector, Vector3};
use rand::Rng;

#[test]
fn anat_fk_equals_eq5_for_several_locked_pitches() {
    let mut r = rng(1);
    for &q6 in &[0.0, 0.3, -0.7, 1.2, std::f64::consts::FRAC_PI_2] {
        let model = Model::<5>::anat_locked(q6, 0.4).unwrap();
        let mut data = Data::new(&model);
        let mut worst: f64 = 0.0;
        for _ in 0..1000 {
            let q = SVector::<f64, 5>::from_fn(|i, _| {
                if i == 0 {
                    r.random_range(-0.15..0.15)
                } else {
                    r.random_range(-2.6..2.6)
                }
            });
            let p = tip_position(&model, &mut data, &q).unwrap();
            let e = anat_eq5(&[q[0], q[1], q[2], q[3], q[4]], q6);
            worst = worst.max((p - Vector3::from(e)).norm());
        }
        assert!(
            worst < 1e-12,
            "q6 = {q6}: FK differs from eq. (5) by {worst:e} m"
        );
    }
}

#[test]
fn anat_model_has_five_active_joints_and_the_tool_tip() {
    let m = Model::<5>::anat();
    let names: Vec<&str> = m.joint_names().iter().map(|n| n.as_str()).collect();
    assert_eq!(names, ["joint1", "joint2", "joint3", "joint4", "joint5"]);
    assert_eq!(m.tip().unwrap().name.as_str(), "tool");
    // Joints 6, 7 and the tool are folded into body 5: total mass of all links but the base.
    assert!((m.total_mass() - (2.0 + 3.0 * 0.5 + 0.3 + 0.2 + 0.1)).abs() < 1e-12);
}

fn check_fixture<const N: usize>(robot: &str) {
    let fx = fixture(robot);
    let model: Model<N> = fx.urdf.build().unwrap();
    let names: Vec<String> = model.joint_names().iter().map(|n| n.to_string()).collect();
    let ref_names: Vec<String> = fx.json["joint_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap().to_string())
        .collect();
    assert_eq!(names, ref_names, "{robot}: joint order");
    let mut data = Data::new(&model);
    let (mut e_pose, mut e_jac, mut e_jdot, mut e_links) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for s in fx.json["samples"].as_array().unwrap() {
        let q: SVector<f64, N> = sv(&s["q"]);
        let v: SVector<f64, N> = sv(&s["v"]);
        e_pose = e_pose.max(rel_err(
            &tip_pose(&model, &mut data, &q).unwrap(),
            &mat::<4, 4>(&s["tip_pose"]),
        ));
        e_jac = e_jac.max(rel_err(
            jacobian(&model, &mut data, &q).unwrap(),
            &mat::<6, N>(&s["jacobian"]),
        ));
        let jd = jdot_qdot(&model, &mut data, &q, &v).unwrap();
        e_jdot = e_jdot.max(rel_err(&jd, &sv::<6>(&s["jdot_v"])));
        anat_core::forward_kinematics(&model, &mut data, &q);
        for (link, pose) in s["body_poses"].as_object().unwrap() {
            let Some((b, p)) = fx.urdf.link_frame(link) else {
                continue;
            };
            let o = if b == anat_core::BASE {
                p
            } else {
                data.o_m_i[b].compose(&p)
            };
            e_links = e_links.max(rel_err(&o.to_homogeneous(), &mat::<4, 4>(pose)));
        }
    }
    assert!(e_pose < 1e-10, "{robot}: tip pose error {e_pose:e}");
    assert!(e_jac < 1e-10, "{robot}: jacobian error {e_jac:e}");
    assert!(e_jdot < 1e-10, "{robot}: J̇q̇ error {e_jdot:e}");
    assert!(e_links < 1e-10, "{robot}: link pose error {e_links:e}");
}

#[test]
fn panda_kinematics_match_pinocchio() {
    check_fixture::<7>("panda");
}
#[test]
fn ur5_kinematics_match_pinocchio() {
    check_fixture::<6>("ur5");
}
#[test]
fn anat_kinematics_match_pinocchio() {
    check_fixture::<5>("anat");
    check_fixture::<5>("anat_q6");
}

fn fd_checks<const N: usize>(model: &Model<N>, seed: u64) {
    let mut r = rng(seed);
    let mut data = Data::new(model);
    let h = 1e-6;
    for _ in 0..50 {
        let q = randn::<N>(&mut r);
        let v = randn::<N>(&mut r);
        let j = *jacobian(model, &mut data, &q).unwrap();
        // J columns vs central differences of the tip position; angular part via rotation.
        for k in 0..N {
            let mut qp = q;
            let mut qm = q;
            qp[k] += h;
            qm[k] -= h;
            let tp = tip_pose(model, &mut data, &qp).unwrap();
            let tm = tip_pose(model, &mut data, &qm).unwrap();
            let dp = (tp.fixed_view::<3, 1>(0, 3) - tm.fixed_view::<3, 1>(0, 3)) / (2.0 * h);
            let dr = (tp.fixed_view::<3, 3>(0, 0) - tm.fixed_view::<3, 3>(0, 0)) / (2.0 * h);
            let r0 = tip_pose(model, &mut data, &q)
                .unwrap()
                .fixed_view::<3, 3>(0, 0)
                .into_owned();
            let w = dr * r0.transpose();
            let ang = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            assert!(
                (dp - j.fixed_view::<3, 1>(0, k)).norm() < 1e-7,
                "linear column {k}"
            );
            assert!(
                (ang - j.fixed_view::<3, 1>(3, k)).norm() < 1e-7,
                "angular column {k}"
            );
        }
        // J̇ q̇ vs d/dt (J(q + t q̇) q̇).
        let jp = *jacobian(model, &mut data, &(q + v * h)).unwrap();
        let jm = *jacobian(model, &mut data, &(q - v * h)).unwrap();
        let fd = (jp - jm) * v / (2.0 * h);
        let jd = jdot_qdot(model, &mut data, &q, &v).unwrap();
        assert!(
            (fd - jd).norm() < 1e-6 * (1.0 + jd.norm()),
            "J̇q̇ {} vs fd {}",
            jd,
            fd
        );
        let _: SMatrix<f64, 6, N> = j;
    }
}

#[test]
fn jacobian_and_jdot_match_finite_differences() {
    fd_checks(&Model::<5>::anat(), 2);
    fd_checks(&random_model::<7>(3, true), 4);
    fd_checks(&random_model::<9>(5, false), 6);
}
