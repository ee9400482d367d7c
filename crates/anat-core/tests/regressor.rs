//! The identification regressor against Pinocchio's joint-torque regressor and
//! against RNEA plus friction and armature.
mod common;
use anat_core::regressor::{
    inertia_to_params, params_to_inertia, pseudo_inertia, Params, Regressor,
};
use anat_core::{friction, regressor, rnea, Data, Model};
use common::*;
use nalgebra::{SMatrix, SVector};

fn check_pinocchio<const N: usize>(robot: &str) {
    let fx = fixture(&format!("regressor_{robot}"));
    let model: Model<N> = fx.urdf.build().unwrap();
    let mut d = Data::new(&model);
    let mut reg = Regressor::<N>::new();
    // Parameters of the loaded model = Pinocchio's toDynamicParameters.
    let params = Params::from_model(&model);
    let pin_params = fx.json["params"].as_array().unwrap();
    assert_eq!(pin_params.len(), N);
    for (i, p) in pin_params.iter().enumerate() {
        let p: SVector<f64, 10> = sv(p);
        let e = (params.inertial[i] - p).norm() / p.norm().max(1.0);
        assert!(
            e <= 1e-12,
            "{robot}: body {} parameters differ by {e:e}",
            i + 1
        );
    }
    let samples = fx.json["samples"].as_array().unwrap();
    assert!(samples.len() >= 20);
    let mut worst = 0.0f64;
    for s in samples {
        let q: SVector<f64, N> = sv(&s["q"]);
        let v: SVector<f64, N> = sv(&s["v"]);
        let a: SVector<f64, N> = sv(&s["a"]);
        let rows = s["regressor"].as_array().unwrap();
        assert_eq!(rows.len(), N);
        regressor(&model, &mut d, &mut reg, &q, &v, &a, 1e-3);
        for (j, row) in rows.iter().enumerate() {
            let row = vecf(row);
            assert_eq!(row.len(), 10 * N);
            for (col, want) in row.iter().enumerate() {
                let got = reg.get(j, col);
                worst = worst.max((got - want).abs() / want.abs().max(1.0));
            }
        }
    }
    assert!(
        worst <= 1e-10,
        "{robot}: inertial columns differ by {worst:e}"
    );
}

#[test]
fn panda_inertial_columns_match_pinocchio() {
    check_pinocchio::<7>("panda");
}

#[test]
fn ur5_inertial_columns_match_pinocchio() {
    check_pinocchio::<6>("ur5");
}

#[test]
fn anat_inertial_columns_match_pinocchio() {
    check_pinocchio::<5>("anat");
}

/// `Y π = RNEA + F q̇ + F_c tanh(q̇ / v_eps)` (RNEA includes the armature).
fn check_identity<const N: usize>(model: &Model<N>, seed: u64) {
    let mut r = rng(seed);
    let model = model.with_armature(randn::<N>(&mut r).abs()).unwrap();
    let p = Params::from_model(&model);
    let mut d = Data::new(&model);
    let mut reg = Regressor::<N>::new();
    let v_eps = 0.05;
    for _ in 0..20 {
        let (q, v, a) = (randn::<N>(&mut r), randn::<N>(&mut r), randn::<N>(&mut r));
        let y = regressor(&model, &mut d, &mut reg, &q, &v, &a, v_eps).apply(&p);
        let want = *rnea(&model, &mut d, &q, &v, &a)
            + friction::viscous(&model, &v)
            + friction::coulomb_smooth(&model, &v, v_eps);
        let e = rel_err(&y, &want);
        assert!(e <= 1e-12, "seed {seed}: Y π − τ relative error {e:e}");
        // The dense row accessor agrees with the structured product.
        let mut row = vec![0.0; Regressor::<N>::COLS];
        let mut pi = vec![0.0; Params::<N>::LEN];
        p.write_to(&mut pi).unwrap();
        for j in 0..N {
            reg.write_row(j, &mut row).unwrap();
            let t: f64 = row.iter().zip(&pi).map(|(a, b)| a * b).sum();
            assert!((t - y[j]).abs() <= 1e-12 * (1.0 + y[j].abs()));
        }
    }
}

#[test]
fn y_pi_equals_rnea_plus_friction_on_random_chains_and_trees() {
    for seed in 0..6 {
        check_identity(&random_model::<7>(seed, true), seed);
        check_identity(&random_model::<9>(100 + seed, false), seed);
    }
    check_identity(&random_model::<1>(7, true), 7);
    check_identity(&random_model::<12>(8, false), 8);
    check_identity(&Model::<5>::anat(), 9);
}

#[test]
fn rows_of_joints_off_the_support_are_zero() {
    // Body i only loads the joints from it to the base.
    let model = random_model::<9>(3, false);
    let mut d = Data::new(&model);
    let mut reg = Regressor::<9>::new();
    let mut r = rng(5);
    regressor(
        &model,
        &mut d,
        &mut reg,
        &randn(&mut r),
        &randn(&mut r),
        &randn(&mut r),
        1e-3,
    );
    for i in 0..9 {
        let mut support = [false; 9];
        let mut j = i;
        while j != anat_core::BASE {
            support[j] = true;
            j = model.parents()[j];
        }
        for (j, s) in support.iter().enumerate() {
            let row = reg.inertial(i).unwrap().column(j).norm();
            assert_eq!(row == 0.0, !s, "body {i}, joint {j}: |row| = {row}");
        }
    }
}

#[test]
fn params_round_trip_through_the_model() {
    let model = random_model::<6>(11, false);
    let mut r = rng(12);
    let model = model.with_armature(randn::<6>(&mut r).abs()).unwrap();
    let p = Params::from_model(&model);
    let mut flat = vec![0.0; Params::<6>::LEN];
    p.write_to(&mut flat).unwrap();
    let back = Params::<6>::from_slice(&flat).unwrap();
    assert_eq!(back, p);
    let m2 = model.with_params(&back).unwrap();
    for i in 0..6 {
        let (a, b) = (&m2.inertias()[i], &model.inertias()[i]);
        assert!((a.mass - b.mass).abs() < 1e-12);
        assert!((a.com - b.com).norm() < 1e-12);
        assert!((a.rot_inertia - b.rot_inertia).norm() < 1e-12);
    }
    assert_eq!(m2.damping(), model.damping());
    assert_eq!(m2.coulomb(), model.coulomb());
    assert_eq!(m2.armature(), model.armature());
}

#[test]
fn dynamic_parameters_by_hand() {
    // A 2 kg box offset by c = (0.1, 0, 0.2): I_o = I_c + m([c]ᵀ[c]).
    let ic = SMatrix::<f64, 3, 3>::from_diagonal(&nalgebra::Vector3::new(0.02, 0.025, 0.03));
    let y = anat_core::Inertia::new(2.0, nalgebra::Vector3::new(0.1, 0.0, 0.2), ic);
    let p = inertia_to_params(&y);
    let want = [
        2.0,
        0.2,
        0.0,
        0.4,
        0.02 + 2.0 * 0.04,
        0.0,
        0.025 + 2.0 * 0.05,
        -2.0 * 0.02,
        0.0,
        0.03 + 2.0 * 0.01,
    ];
    for k in 0..10 {
        assert!(
            (p[k] - want[k]).abs() < 1e-15,
            "param {k}: {} vs {}",
            p[k],
            want[k]
        );
    }
    let back = params_to_inertia(&p).unwrap();
    assert!((back.rot_inertia - ic).norm() < 1e-15);
    // Physical: the pseudo-inertia is positive definite; a rod-thin body that
    // breaks the triangle inequality is not.
    assert!(pseudo_inertia(&p).symmetric_eigenvalues().min() > 0.0);
    let mut bad = p;
    bad[9] += 1.0; // I_zz far above I_xx + I_yy
    assert!(pseudo_inertia(&bad).symmetric_eigenvalues().min() < 0.0);
    // Zero or negative mass has no centre of mass.
    let mut zero = p;
    zero[0] = 0.0;
    assert!(params_to_inertia(&zero).is_err());
}

#[test]
fn with_params_rejects_unphysical_bodies() {
    let model = Model::<5>::anat();
    let mut p = Params::from_model(&model);
    p.inertial[2][9] += 1.0;
    match model.with_params(&p) {
        Err(anat_core::Error::InvalidBody { body, .. }) => assert_eq!(body, 2),
        other => panic!("expected InvalidBody for body 2, got {other:?}"),
    }
    let mut p = Params::from_model(&model);
    p.coulomb[3] = -0.1;
    assert!(matches!(
        model.with_params(&p),
        Err(anat_core::Error::InvalidBody { body: 3, .. })
    ));
}

#[test]
fn a_regressor_reused_on_another_tree_is_cleared() {
    // The zero pattern off each body's support is kept between calls; a model
    // with another parent array must not see the previous one's entries.
    let tree = random_model::<6>(21, false);
    let chain = random_model::<6>(22, true);
    let mut r = rng(23);
    let (q, v, a) = (randn::<6>(&mut r), randn::<6>(&mut r), randn::<6>(&mut r));
    let mut reused = Regressor::<6>::new();
    let mut d = Data::new(&chain);
    regressor(&chain, &mut d, &mut reused, &q, &v, &a, 1e-3);
    regressor(&tree, &mut d, &mut reused, &q, &v, &a, 1e-3);
    let mut fresh = Regressor::<6>::new();
    regressor(&tree, &mut d, &mut fresh, &q, &v, &a, 1e-3);
    assert_ne!(tree.parents(), chain.parents());
    for i in 0..6 {
        assert_eq!(reused.inertial(i), fresh.inertial(i), "body {i}");
    }
    assert!(fresh.inertial(6).is_none());
}
