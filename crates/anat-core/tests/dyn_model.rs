//! The dynamically sized path (`DynModel`, `DynData`): bit for bit the
//! const-generic one on the same bodies (the same code, only the sizes differ),
//! RNEA = B a + C v + G and ABA ∘ RNEA = id past 30 DOF, and the frame
//! kinematics of a model loaded without a tip.
mod common;
use anat_core::kinematics::{frame_jacobian, frame_jdot_qdot, frame_pose};
use anat_core::{
    aba, coriolis_matrix, crba, forward_kinematics, gravity_torque, jacobian, jdot_qdot,
    modified_rnea, rnea, tip_pose, Data, DynData, DynModel, Error, Frame, Ik, IkConfig, Model,
    ModelOf, Se3, UrdfModel, UrdfOptions,
};
use common::*;
use nalgebra::{DVector, Matrix3, SVector, Vector3};
use std::path::PathBuf;

fn good(file: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/good_urdf")
        .join(file)
}

fn dv<const N: usize>(v: &SVector<f64, N>) -> DVector<f64> {
    DVector::from_column_slice(v.as_slice())
}

/// Every algorithm on `Model<N>` and on the `DynModel` of the same bodies
/// gives identical bits.
fn same_bits<const N: usize>(seed: u64, chain: bool, principal: bool) {
    let (bodies, tip) = random_bodies(N, seed, chain, principal);
    let g = [0.3, -0.2, -9.81];
    let mc = Model::<N>::from_bodies("r", &bodies, tip.clone(), g).unwrap();
    let md = DynModel::from_bodies("r", &bodies, tip, g).unwrap();
    let arm = SVector::<f64, N>::from_fn(|i, _| 0.01 * (i % 3) as f64);
    let (mc, md) = (
        mc.with_armature(arm).unwrap(),
        md.with_armature(dv(&arm)).unwrap(),
    );
    assert_eq!(md.dof(), N);
    let (mut dc, mut dd) = (Data::new(&mc), DynData::new(&md));
    let frame = Frame {
        name: anat_core::model::name("mid"),
        body: N / 2,
        placement: Se3::new(Matrix3::identity(), Vector3::new(0.05, -0.02, 0.1)),
    };
    let mut r = rng(seed + 100);
    let label = format!("N = {N}, seed {seed}, chain {chain}, principal {principal}");
    for _ in 0..3 {
        let [q, v, a, w] = [0; 4].map(|_| randn::<N>(&mut r));
        let (qd, vd, ad, wd) = (dv(&q), dv(&v), dv(&a), dv(&w));
        macro_rules! same {
            ($what:literal, $c:expr, $d:expr) => {{
                let (c, d) = ($c.as_slice().to_vec(), $d.as_slice().to_vec());
                assert!(c == d, "{label}: {} differs:\n{c:?}\n{d:?}", $what);
            }};
        }
        same!(
            "rnea",
            rnea(&mc, &mut dc, &q, &v, &a),
            rnea(&md, &mut dd, &qd, &vd, &ad)
        );
        same!(
            "modified_rnea",
            modified_rnea(&mc, &mut dc, &q, &v, &w, &a),
            modified_rnea(&md, &mut dd, &qd, &vd, &wd, &ad)
        );
        same!(
            "gravity_torque",
            gravity_torque(&mc, &mut dc, &q),
            gravity_torque(&md, &mut dd, &qd)
        );
        same!(
            "coriolis_matrix",
            coriolis_matrix(&mc, &mut dc, &q, &v),
            coriolis_matrix(&md, &mut dd, &qd, &vd)
        );
        same!("crba", crba(&mc, &mut dc, &q), crba(&md, &mut dd, &qd));
        same!(
            "aba",
            aba(&mc, &mut dc, &q, &v, &a),
            aba(&md, &mut dd, &qd, &vd, &ad)
        );
        forward_kinematics(&mc, &mut dc, &q);
        forward_kinematics(&md, &mut dd, &qd);
        for i in 0..N {
            same!(
                "o_m_i",
                dc.o_m_i[i].to_homogeneous(),
                dd.o_m_i[i].to_homogeneous()
            );
        }
        same!(
            "tip_pose",
            tip_pose(&mc, &mut dc, &q).unwrap(),
            tip_pose(&md, &mut dd, &qd).unwrap()
        );
        same!(
            "jacobian",
            jacobian(&mc, &mut dc, &q).unwrap(),
            jacobian(&md, &mut dd, &qd).unwrap()
        );
        same!(
            "jdot_qdot",
            jdot_qdot(&mc, &mut dc, &q, &v).unwrap(),
            jdot_qdot(&md, &mut dd, &qd, &vd).unwrap()
        );
        same!(
            "frame_pose",
            frame_pose(&mc, &mut dc, &q, &frame).unwrap(),
            frame_pose(&md, &mut dd, &qd, &frame).unwrap()
        );
        same!(
            "frame_jacobian",
            frame_jacobian(&mc, &mut dc, &q, &frame).unwrap(),
            frame_jacobian(&md, &mut dd, &qd, &frame).unwrap()
        );
        same!(
            "frame_jdot_qdot",
            frame_jdot_qdot(&mc, &mut dc, &q, &v, &frame).unwrap(),
            frame_jdot_qdot(&md, &mut dd, &qd, &vd, &frame).unwrap()
        );
    }
}

#[test]
fn dyn_equals_const_bit_for_bit_on_chains_and_trees() {
    same_bits::<7>(1, true, false);
    same_bits::<7>(2, false, false);
    same_bits::<7>(3, false, true);
    same_bits::<12>(4, false, false);
    same_bits::<40>(5, false, false);
    same_bits::<40>(6, true, true);
}

/// Past 30 DOF: RNEA(q, v, a) = B(q) a + C(q, v) v + G(q) (the three built
/// by separate algorithms), ABA inverts RNEA, and B is symmetric positive
/// definite.
fn identities(n: usize, seed: u64, chain: bool) {
    let m = random_dyn_model(n, seed, chain);
    let mut d = DynData::new(&m);
    let mut r = rng(seed);
    for _ in 0..3 {
        let (q, v, a) = (
            randn_dyn(&mut r, n),
            randn_dyn(&mut r, n),
            randn_dyn(&mut r, n),
        );
        let tau = rnea(&m, &mut d, &q, &v, &a).clone();
        let b = crba(&m, &mut d, &q).clone();
        let c = coriolis_matrix(&m, &mut d, &q, &v).clone();
        let g = gravity_torque(&m, &mut d, &q).clone();
        let sum = &b * &a + &c * &v + &g;
        let err = (&tau - &sum).norm() / tau.norm().max(1.0);
        assert!(
            err < 1e-10,
            "n = {n}, chain {chain}: RNEA vs B a + C v + G: {err:e}"
        );
        assert!((&b - b.transpose()).norm() < 1e-12 * b.norm());
        assert!(b.clone().cholesky().is_some(), "B not positive definite");
        let ddq = aba(&m, &mut d, &q, &v, &tau).clone();
        let err = (&ddq - &a).norm() / a.norm();
        assert!(
            err < 1e-8,
            "n = {n}, chain {chain}: ABA(RNEA) vs a: {err:e}"
        );
    }
}

#[test]
fn dyn_identities_past_30_dof() {
    identities(33, 11, true);
    identities(40, 12, false);
    identities(64, 13, false);
}

#[test]
fn the_13_joint_chain_loads_dynamically_and_matches_its_const_twin() {
    let u = UrdfModel::from_file(good("too_many_joints.urdf"), &UrdfOptions::default()).unwrap();
    assert_eq!(u.dof(), 13);
    let md = u.build_dyn().unwrap();
    let mc: Model<13> = u.build().unwrap();
    let mut r = rng(9);
    let (q, v, a) = (
        randn::<13>(&mut r),
        randn::<13>(&mut r),
        randn::<13>(&mut r),
    );
    let tc = *rnea(&mc, &mut Data::new(&mc), &q, &v, &a);
    let td = rnea(&md, &mut DynData::new(&md), &dv(&q), &dv(&v), &dv(&a)).clone();
    assert_eq!(tc.as_slice(), td.as_slice());
    // Every joint turns about the same vertical line: the leaf l13 sits at
    // z = 13 × 0.1 m whatever q, its frame turned by the sum of the angles.
    let l13 = u.frame("l13").unwrap();
    let pose = frame_pose(&md, &mut DynData::new(&md), &dv(&q), &l13).unwrap();
    let sum: f64 = q.iter().sum();
    let expect = Se3::from_xyz_rpy([0.0, 0.0, 1.3], [0.0, 0.0, sum]).to_homogeneous();
    assert!((pose - expect).norm() < 1e-12, "{pose}");
}

/// A tree with several leaves and no tip chosen: loads, the tip kinematics
/// and the IK are typed errors, every link is a frame.
#[test]
fn a_tipless_tree_serves_every_link_as_a_frame() {
    let path = good("several_leaves.urdf");
    let u = UrdfModel::from_file(&path, &UrdfOptions::default()).unwrap();
    assert!(u.tip.is_none());
    let m: Model<3> = u.build().unwrap();
    let md = u.build_dyn().unwrap();
    assert!(m.tip().is_none() && md.tip().is_none());
    let mut d = Data::new(&m);
    let q = SVector::<f64, 3>::new(0.3, -0.7, 1.1);
    for e in [
        tip_pose(&m, &mut d, &q).unwrap_err(),
        jacobian(&m, &mut d, &q).map(|_| ()).unwrap_err(),
        jdot_qdot(&m, &mut d, &q, &q).map(|_| ()).unwrap_err(),
        Ik::new(&m, q, IkConfig::new(q)).map(|_| ()).unwrap_err(),
        anat_core::experiment::solve_position(&m, &Vector3::zeros(), q, 1e-6)
            .map(|_| ())
            .unwrap_err(),
    ] {
        assert!(
            matches!(&e, Error::NoTip { robot } if robot.as_str() == "leaves"),
            "{e:?}"
        );
        assert!(e.to_string().contains("leaves"), "{e}");
    }
    // By hand: torso, then shoulder_l / shoulder_r, all about z through the
    // base origin; the camera rides on the chest 0.3 m above the torso joint.
    let pose = |link: &str| frame_pose(&m, &mut Data::new(&m), &q, &u.frame(link).unwrap());
    let hand = |z: f64, angle: f64| Se3::from_xyz_rpy([0.0, 0.0, z], [0.0, 0.0, angle]);
    let cases = [
        ("chest", hand(0.1, q[0])),
        ("hand_left", hand(0.2, q[0] + q[1])),
        ("hand_right", hand(0.2, q[0] + q[2])),
        ("camera", hand(0.4, q[0])),
        ("base", Se3::IDENTITY),
    ];
    for (link, expect) in cases {
        let p = pose(link).unwrap();
        assert!((p - expect.to_homogeneous()).norm() < 1e-12, "{link}: {p}");
    }
    // Unknown links name the link and the file.
    let e = u.frame("hand_middle").unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("hand_middle")
            && msg.contains("several_leaves.urdf")
            && msg.contains("camera"),
        "{msg}"
    );
    // A frame of another model's body is a typed error, not a panic.
    let far = Frame {
        body: 7,
        ..u.frame("camera").unwrap()
    };
    assert!(matches!(
        frame_pose(&m, &mut d, &q, &far),
        Err(Error::InvalidBody { body: 7, .. })
    ));
}

/// Frame Jacobians against central differences of the frame pose, on a
/// random tree, for frames on inner and leaf bodies (fixed and dynamic path).
fn fd_check<D: anat_core::Dof>(m: &ModelOf<D>, q0: &[f64], frame: &Frame)
where
    nalgebra::DefaultAllocator: anat_core::dof::DofAlloc<D>,
{
    let mut d = anat_core::DataOf::new(m);
    let q = m.vector(q0).unwrap();
    let j = frame_jacobian(m, &mut d, &q, frame).unwrap().clone();
    let h = 1e-6;
    for k in 0..m.dof() {
        let mut qp = q.clone();
        let mut qm = q.clone();
        qp[k] += h;
        qm[k] -= h;
        let tp = frame_pose(m, &mut d, &qp, frame).unwrap();
        let tm = frame_pose(m, &mut d, &qm, frame).unwrap();
        let dp = (tp.fixed_view::<3, 1>(0, 3) - tm.fixed_view::<3, 1>(0, 3)) / (2.0 * h);
        let dr = (tp.fixed_view::<3, 3>(0, 0) - tm.fixed_view::<3, 3>(0, 0)) / (2.0 * h);
        let r0 = frame_pose(m, &mut d, &q, frame).unwrap();
        let w = dr * r0.fixed_view::<3, 3>(0, 0).transpose();
        let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
        for i in 0..3 {
            assert!((j[(i, k)] - dp[i]).abs() < 1e-7, "lin {i},{k}");
            assert!((j[(3 + i, k)] - omega[i]).abs() < 1e-7, "ang {i},{k}");
        }
    }
}

#[test]
fn frame_jacobians_match_finite_differences() {
    let m = random_model::<9>(21, false);
    let md = random_dyn_model(35, 22, false);
    let mut r = rng(5);
    for body in [0, 3, 8] {
        let f = Frame {
            name: anat_core::model::name("f"),
            body,
            placement: Se3::from_xyz_rpy([0.1, 0.0, -0.05], [0.2, 0.1, -0.3]),
        };
        fd_check(&m, randn::<9>(&mut r).as_slice(), &f);
    }
    for body in [0, 17, 34] {
        let f = Frame {
            name: anat_core::model::name("f"),
            body,
            placement: Se3::from_xyz_rpy([0.0, 0.1, 0.05], [-0.2, 0.4, 0.3]),
        };
        fd_check(&md, randn_dyn(&mut r, 35).as_slice(), &f);
    }
}

#[test]
fn wrong_lengths_are_typed_errors() {
    let md = random_dyn_model(20, 1, true);
    assert!(matches!(
        md.vector(&[0.0; 19]),
        Err(Error::DimensionMismatch {
            expected: 20,
            got: 19,
            ..
        })
    ));
    assert!(md.with_armature(DVector::zeros(21)).is_err());
    assert!(md.check_position_limits(&DVector::zeros(3)).is_err());
}
