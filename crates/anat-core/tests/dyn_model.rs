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

/// A URDF with no moving joint (only fixed joints, or every joint locked) is
/// a model with nq = 0, as in Pinocchio: empty dynamics, the poses of a fixed
/// tree. By hand from the files.
#[test]
fn a_urdf_without_moving_joints_is_a_0_dof_model() {
    let u = UrdfModel::from_file(good("fixed_only.urdf"), &UrdfOptions::default()).unwrap();
    assert_eq!(u.dof(), 0);
    assert!(u.joint_names().is_empty());
    // The single leaf is the tip: the plate, bolted 0.1 m above the base.
    let plate = Se3::from_xyz_rpy([0.0, 0.0, 0.1], [0.0, 0.0, 0.0]);
    let md = u.build_dyn().unwrap();
    assert_eq!(md.dof(), 0);
    assert_eq!(md.total_mass(), 0.0, "no moving body");
    let mut d = DynData::new(&md);
    let z = DVector::<f64>::zeros(0);
    assert_eq!(rnea(&md, &mut d, &z, &z, &z).len(), 0);
    assert_eq!(
        anat_core::checked::try_rnea(&md, &mut d, &z, &z, &z)
            .unwrap()
            .len(),
        0
    );
    assert_eq!(crba(&md, &mut d, &z).shape(), (0, 0));
    assert_eq!(
        anat_core::checked::try_crba(&md, &mut d, &z)
            .unwrap()
            .shape(),
        (0, 0)
    );
    assert_eq!(coriolis_matrix(&md, &mut d, &z, &z).shape(), (0, 0));
    assert_eq!(gravity_torque(&md, &mut d, &z).len(), 0);
    assert_eq!(aba(&md, &mut d, &z, &z, &z).len(), 0);
    assert_eq!(
        anat_core::checked::try_aba(&md, &mut d, &z, &z, &z)
            .unwrap()
            .len(),
        0
    );
    let p = tip_pose(&md, &mut d, &z).unwrap();
    assert!((p - plate.to_homogeneous()).norm() < 1e-15, "{p}");
    let f = u.frame("base").unwrap();
    assert_eq!(
        frame_pose(&md, &mut d, &z, &f).unwrap(),
        Se3::IDENTITY.to_homogeneous()
    );
    assert_eq!(jacobian(&md, &mut d, &z).unwrap().shape(), (6, 0));
    assert_eq!(
        jdot_qdot(&md, &mut d, &z, &z).unwrap(),
        nalgebra::Vector6::zeros()
    );
    // A wrong length is still refused: the model has no joint to set.
    assert!(matches!(
        anat_core::checked::try_rnea(&md, &mut d, &z, &z, &DVector::zeros(1)),
        Err(Error::DimensionMismatch {
            what: "a",
            expected: 0,
            got: 1
        })
    ));
    // The compile-time path takes it as Model<0>; Model<1> is a typed mismatch.
    let m0: Model<0> = u.build().unwrap();
    let mut d0 = Data::new(&m0);
    let z0 = SVector::<f64, 0>::zeros();
    assert_eq!(rnea(&m0, &mut d0, &z0, &z0, &z0).len(), 0);
    assert!((tip_pose(&m0, &mut d0, &z0).unwrap() - plate.to_homogeneous()).norm() < 1e-15);
    assert!(matches!(
        u.build::<1>(),
        Err(Error::DofMismatch {
            expected: 1,
            got: 0
        })
    ));

    // Every joint of a tree locked: the poses of the frozen tree.
    let opts = UrdfOptions::default()
        .lock("torso", 0.1)
        .lock("shoulder_l", 0.2)
        .lock("shoulder_r", 0.3);
    let u = UrdfModel::from_file(good("several_leaves.urdf"), &opts).unwrap();
    assert_eq!(u.dof(), 0);
    let md = u.build_dyn().unwrap();
    let mut d = DynData::new(&md);
    let hand = |z: f64, angle: f64| Se3::from_xyz_rpy([0.0, 0.0, z], [0.0, 0.0, angle]);
    for (link, expect) in [
        ("chest", hand(0.1, 0.1)),
        ("hand_left", hand(0.2, 0.1 + 0.2)),
        ("hand_right", hand(0.2, 0.1 + 0.3)),
        ("camera", hand(0.4, 0.1)),
    ] {
        let p = frame_pose(&md, &mut d, &z, &u.frame(link).unwrap()).unwrap();
        assert!((p - expect.to_homogeneous()).norm() < 1e-12, "{link}: {p}");
    }
}

/// The `try_*` forms and the kinematics refuse a joint vector or a `data` of
/// the wrong size with a typed error naming the argument (no panic, no
/// partial read), and equal the plain algorithms bit for bit otherwise.
#[test]
fn dyn_entry_points_check_every_length() {
    use anat_core::checked::*;
    let n = 20;
    let md = random_dyn_model(n, 1, false);
    let other = random_dyn_model(n + 1, 2, false);
    let mut r = rng(3);
    let [q, v, w, a] = [0; 4].map(|_| randn_dyn(&mut r, n));
    let (mut d, mut d2) = (DynData::new(&md), DynData::new(&md));
    let frame = Frame {
        name: anat_core::model::name("mid"),
        body: n / 2,
        placement: Se3::IDENTITY,
    };
    // Correct sizes: the plain algorithm's bits.
    let same = |x: &[f64], y: &[f64], what: &str| assert!(x == y, "{what} differs");
    same(
        try_rnea(&md, &mut d, &q, &v, &a).unwrap().as_slice(),
        rnea(&md, &mut d2, &q, &v, &a).as_slice(),
        "rnea",
    );
    same(
        try_modified_rnea(&md, &mut d, &q, &v, &w, &a)
            .unwrap()
            .as_slice(),
        modified_rnea(&md, &mut d2, &q, &v, &w, &a).as_slice(),
        "modified_rnea",
    );
    same(
        try_gravity_torque(&md, &mut d, &q).unwrap().as_slice(),
        gravity_torque(&md, &mut d2, &q).as_slice(),
        "gravity_torque",
    );
    same(
        try_coriolis_matrix(&md, &mut d, &q, &v).unwrap().as_slice(),
        coriolis_matrix(&md, &mut d2, &q, &v).as_slice(),
        "coriolis_matrix",
    );
    same(
        try_crba(&md, &mut d, &q).unwrap().as_slice(),
        crba(&md, &mut d2, &q).as_slice(),
        "crba",
    );
    same(
        try_aba(&md, &mut d, &q, &v, &a).unwrap().as_slice(),
        aba(&md, &mut d2, &q, &v, &a).as_slice(),
        "aba",
    );
    try_forward_kinematics(&md, &mut d, &q).unwrap();
    forward_kinematics(&md, &mut d2, &q);
    assert_eq!(d.o_m_i, d2.o_m_i);

    // Each argument in turn too short and too long.
    type Call = fn(&DynModel, &mut DynData, [&DVector<f64>; 4], &Frame) -> Result<(), Error>;
    let calls: [(&str, &[&str], Call); 15] = [
        ("try_rnea", &["q", "v", "a"], |m, d, x, _| {
            try_rnea(m, d, x[0], x[1], x[2]).map(drop)
        }),
        ("try_modified_rnea", &["q", "v", "w", "a"], |m, d, x, _| {
            try_modified_rnea(m, d, x[0], x[1], x[2], x[3]).map(drop)
        }),
        ("try_gravity_torque", &["q"], |m, d, x, _| {
            try_gravity_torque(m, d, x[0]).map(drop)
        }),
        ("try_coriolis_matrix", &["q", "v"], |m, d, x, _| {
            try_coriolis_matrix(m, d, x[0], x[1]).map(drop)
        }),
        ("try_crba", &["q"], |m, d, x, _| {
            try_crba(m, d, x[0]).map(drop)
        }),
        ("try_aba", &["q", "v", "tau"], |m, d, x, _| {
            try_aba(m, d, x[0], x[1], x[2]).map(drop)
        }),
        ("try_forward_kinematics", &["q"], |m, d, x, _| {
            try_forward_kinematics(m, d, x[0])
        }),
        ("tip_pose", &["q"], |m, d, x, _| {
            tip_pose(m, d, x[0]).map(drop)
        }),
        ("tip_position", &["q"], |m, d, x, _| {
            anat_core::tip_position(m, d, x[0]).map(drop)
        }),
        ("jacobian", &["q"], |m, d, x, _| {
            jacobian(m, d, x[0]).map(drop)
        }),
        ("position_jacobian", &["q"], |m, d, x, _| {
            anat_core::position_jacobian(m, d, x[0]).map(drop)
        }),
        ("jdot_qdot", &["q", "v"], |m, d, x, _| {
            jdot_qdot(m, d, x[0], x[1]).map(drop)
        }),
        ("frame_pose", &["q"], |m, d, x, f| {
            frame_pose(m, d, x[0], f).map(drop)
        }),
        ("frame_jacobian", &["q"], |m, d, x, f| {
            frame_jacobian(m, d, x[0], f).map(drop)
        }),
        ("frame_jdot_qdot", &["q", "v"], |m, d, x, f| {
            frame_jdot_qdot(m, d, x[0], x[1], f).map(drop)
        }),
    ];
    let good_args = [&q, &v, &w, &a];
    for (name, args, call) in calls {
        call(&md, &mut d, good_args, &frame).unwrap_or_else(|e| panic!("{name}: {e}"));
        for (k, &arg) in args.iter().enumerate() {
            for len in [n - 1, n + 1, 0] {
                let bad = DVector::from_element(len, 0.1);
                let mut x = good_args;
                x[k] = &bad;
                let e = call(&md, &mut d, x, &frame).unwrap_err();
                assert_eq!(
                    e,
                    Error::DimensionMismatch {
                        what: arg,
                        expected: n,
                        got: len
                    },
                    "{name}, `{arg}` of length {len}"
                );
                assert!(
                    e.to_string()
                        .contains(&format!("`{arg}` has length {len}, expected {n}")),
                    "{e}"
                );
            }
        }
        // The buffers of a 21-joint model.
        let mut wrong = DynData::new(&other);
        let e = call(&md, &mut wrong, good_args, &frame).unwrap_err();
        assert!(
            matches!(e, Error::DimensionMismatch { what, expected, got: 21 }
                if what.starts_with("data") && expected == n),
            "{name}: {e:?}"
        );
    }
    let mut wrong = DynData::new(&other);
    assert!(matches!(
        anat_core::kinematics::jacobian_from_poses(&md, &mut wrong),
        Err(Error::DimensionMismatch { got: 21, .. })
    ));
    // The try_ forms also refuse NaN, naming argument and entry.
    let mut nan = v.clone();
    nan[4] = f64::NAN;
    assert!(matches!(
        try_aba(&md, &mut d, &q, &nan, &a),
        Err(Error::NonFinite {
            what: "v",
            index: 4,
            ..
        })
    ));
    // The Const path takes the same calls (its lengths fixed by the type).
    let m3 = random_model::<3>(4, true);
    let q3 = randn::<3>(&mut r);
    let (mut e3, mut f3) = (Data::new(&m3), Data::new(&m3));
    same(
        try_rnea(&m3, &mut e3, &q3, &q3, &q3).unwrap().as_slice(),
        rnea(&m3, &mut f3, &q3, &q3, &q3).as_slice(),
        "rnea (Const)",
    );
}

/// Where the mass matrix is singular, `try_aba` names the joint that moves
/// no inertia (and its unit) instead of returning unbounded accelerations.
/// By hand: a revolute joint turning a point mass on its own axis, and a
/// prismatic joint carrying nothing, give each a zero row in M (crba confirms).
#[test]
fn try_aba_names_the_joint_where_the_mass_matrix_is_singular() {
    use anat_core::checked::try_aba;
    use anat_core::{BodySpec, Inertia, JointKind, JointLimits, BASE};
    let body = |name: &str, parent, joint, inertia| BodySpec {
        name: anat_core::model::name(name),
        parent,
        joint,
        placement: Se3::from_xyz_rpy([0.0, 0.2, 0.0], [0.0, 0.0, 0.0]),
        inertia,
        limits: JointLimits::default(),
        damping: 0.0,
        coulomb: 0.0,
    };
    let solid = Inertia::new(2.0, Vector3::new(0.1, 0.0, 0.0), Matrix3::identity() * 0.01);
    let point_on_axis = Inertia::new(0.5, Vector3::zeros(), Matrix3::zeros());
    let cases = [
        (JointKind::RevoluteZ, point_on_axis, "kg·m²"),
        (JointKind::PrismaticY, Inertia::ZERO, "kg"),
    ];
    for (kind, leaf, unit) in cases {
        let bodies = [
            body("shoulder", BASE, JointKind::RevoluteZ, solid),
            body("elbow", 0, JointKind::RevoluteX, solid),
            body("wrist", 1, kind, leaf),
        ];
        let md = DynModel::from_bodies("r", &bodies, None, [0.0, 0.0, -9.81]).unwrap();
        let mut d = DynData::new(&md);
        let q = DVector::from_column_slice(&[0.3, -0.4, 0.5]);
        let v = DVector::from_column_slice(&[0.1, 0.2, -0.3]);
        let m = crba(&md, &mut d, &q).clone();
        assert!(m.row(2).amax() < 1e-15, "{kind:?}: M row 3 = {}", m.row(2));
        let e = try_aba(&md, &mut d, &q, &v, &v).unwrap_err();
        match &e {
            Error::SingularMassMatrix {
                joint: 2,
                name,
                pivot,
                unit: u,
            } if name.as_str() == "wrist" && *pivot < 1e-15 && *u == unit => {}
            other => panic!("{kind:?}: {other:?}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("mass matrix is singular")
                && msg.contains("joint 3 'wrist'")
                && msg.contains(unit),
            "{msg}"
        );
        // The plain algorithm gives no usable answer there.
        assert!(aba(&md, &mut d, &q, &v, &v).iter().any(|x| !x.is_finite()));
    }
    // Armature on that joint makes M regular again: try_aba answers, and the
    // answer solves M q̈ = τ − h (h from rnea at q̈ = 0).
    let bodies = [
        body("shoulder", BASE, JointKind::RevoluteZ, solid),
        body("elbow", 0, JointKind::RevoluteX, solid),
        body("wrist", 1, JointKind::RevoluteZ, point_on_axis),
    ];
    let md = DynModel::from_bodies("r", &bodies, None, [0.0, 0.0, -9.81])
        .unwrap()
        .with_armature(DVector::from_column_slice(&[0.0, 0.0, 0.02]))
        .unwrap();
    let mut d = DynData::new(&md);
    let q = DVector::from_column_slice(&[0.3, -0.4, 0.5]);
    let v = DVector::from_column_slice(&[0.1, 0.2, -0.3]);
    let tau = DVector::from_column_slice(&[1.0, -2.0, 0.5]);
    let ddq = try_aba(&md, &mut d, &q, &v, &tau).unwrap().clone();
    let h = rnea(&md, &mut d, &q, &v, &DVector::zeros(3)).clone();
    let m = crba(&md, &mut d, &q).clone();
    let res = m * ddq - (tau - h);
    assert!(res.amax() < 1e-12, "residual {res}");
}
