//! Base parameters against the classical regrouping worked out by hand.
use anat_core::model::{name, BodySpec, JointLimits, TipSpec, BASE};
use anat_core::regressor::{param_count, Params};
use anat_core::{regressor, Data, Inertia, JointKind, Model, Regressor, Se3};
use anat_ident::{param_name, BaseConfig, BaseParams};
use nalgebra::{DVector, Matrix3, SVector, Vector3};

/// A planar 2R arm (both axes z, gravity along −y in the plane), link 1 of
/// length `l1`.
fn planar_2r(l1: f64) -> Model<2> {
    let body = |parent, x: f64, m: f64| BodySpec {
        name: name(if parent == BASE { "j1" } else { "j2" }),
        parent,
        joint: JointKind::RevoluteZ,
        placement: Se3::new(Matrix3::identity(), Vector3::new(x, 0.0, 0.0)),
        inertia: Inertia::new(
            m,
            Vector3::new(0.1, 0.02, 0.01),
            Matrix3::from_diagonal(&Vector3::new(0.01, 0.012, 0.015)),
        ),
        limits: JointLimits::default(),
        damping: 0.1,
        coulomb: 0.05,
    };
    let tip = TipSpec {
        name: name("tip"),
        body: 1,
        placement: Se3::IDENTITY,
    };
    Model::from_bodies(
        "2r",
        &[body(BASE, 0.0, 1.0), body(0, l1, 0.7)],
        tip,
        [0.0, -9.81, 0.0],
    )
    .unwrap()
    .with_armature(SVector::from([0.02, 0.01]))
    .unwrap()
}

fn col(name: &str) -> usize {
    (0..param_count(2))
        .find(|&c| param_name(2, c) == name)
        .unwrap()
}

#[test]
fn planar_2r_regroups_as_by_hand() {
    let l1 = 0.4;
    let model = planar_2r(l1);
    let b = BaseParams::find(&model, &BaseConfig::default()).unwrap();
    // Khalil's regrouping of a planar 2R: MXR1 = MX1 + l1 M2, MY1,
    // ZZR1 = ZZ1 + Ia1 + l1² M2, MX2, MY2, ZZ2, friction of both joints and
    // the armature of joint 2.
    let want = [
        "mc_x_1", "mc_y_1", "I_zz_1", "mc_x_2", "mc_y_2", "I_zz_2", "fv_1", "fc_1", "fv_2", "fc_2",
        "ia_2",
    ];
    assert_eq!(b.names, want);
    assert_eq!(b.rank, want.len());
    let k = |base: &str| b.names.iter().position(|n| n == base).unwrap();
    let p = &b.combination;
    assert!((p[(k("mc_x_1"), col("m_2"))] - l1).abs() < 1e-9);
    assert!((p[(k("I_zz_1"), col("m_2"))] - l1 * l1).abs() < 1e-9);
    assert!((p[(k("I_zz_1"), col("ia_1"))] - 1.0).abs() < 1e-9);
    // Nothing else is regrouped: each row is its own column plus those.
    let nonzero: usize = p.iter().filter(|x| **x != 0.0).count();
    assert_eq!(
        nonzero,
        want.len() + 3,
        "{}",
        (0..b.len())
            .map(|r| b.describe(r))
            .collect::<Vec<_>>()
            .join("\n")
    );
    assert_eq!(b.regrouped, vec![col("m_2"), col("ia_1")]);
    // m_1 (on the axis), mc_z, and every moment but I_zz are dropped.
    for d in [
        "m_1", "mc_z_1", "I_xx_1", "I_xy_1", "I_yy_1", "I_xz_1", "I_yz_1", "mc_z_2", "I_yz_2",
    ] {
        assert!(b.dropped.contains(&col(d)), "{d} should be dropped");
    }
    assert_eq!(b.describe(k("I_zz_1")), "I_zz_1 + 0.160000 m_2 + ia_1");
}

/// The defining property: `W π = W_B (P π)` at states the search never saw.
fn check_projection<const N: usize>(model: &Model<N>) {
    let b = BaseParams::find(model, &BaseConfig::default()).unwrap();
    let mut pi = vec![0.0; Params::<N>::LEN];
    Params::from_model(model).write_to(&mut pi).unwrap();
    let beta = b.project(&DVector::from_vec(pi));
    let mut d = Data::new(model);
    let mut reg = Regressor::<N>::new();
    let mut r = anat_core::rng::SplitMix64::new(12345);
    for _ in 0..20 {
        let q = SVector::<f64, N>::from_fn(|_, _| r.normal());
        let v = SVector::<f64, N>::from_fn(|_, _| r.normal());
        let a = SVector::<f64, N>::from_fn(|_, _| r.normal());
        regressor(model, &mut d, &mut reg, &q, &v, &a, 1e-3);
        let full = reg.apply(&Params::from_model(model));
        for j in 0..N {
            let t: f64 = b
                .base
                .iter()
                .enumerate()
                .map(|(k, &c)| reg.get(j, c) * beta[k])
                .sum();
            assert!(
                (t - full[j]).abs() <= 1e-9 * (1.0 + full[j].abs()),
                "joint {}: {t} vs {}",
                j + 1,
                full[j]
            );
        }
    }
}

#[test]
fn base_parameters_reproduce_the_torques_of_the_full_ones() {
    check_projection(&Model::<5>::anat());
    check_projection(&planar_2r(0.3));
}

#[test]
fn anat_lift_carries_the_total_mass() {
    // Every body rides on the lift: its gravity load is g Σ m, so m_1 is the
    // total mass and no other mass is identifiable on its own.
    let model = Model::<5>::anat();
    let b = BaseParams::find(&model, &BaseConfig::default()).unwrap();
    let k = b.names.iter().position(|n| n == "m_1").unwrap();
    for i in 2..=5 {
        assert_eq!(b.combination[(k, col5(&format!("m_{i}")))], 1.0);
        assert!(!b.names.contains(&format!("m_{i}")));
    }
}

fn col5(name: &str) -> usize {
    (0..param_count(5))
        .find(|&c| param_name(5, c) == name)
        .unwrap()
}
