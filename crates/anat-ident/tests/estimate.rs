//! Estimation: exact recovery from model-generated torques, typed refusals of
//! poor excitation and bad rows, and the physically consistent fit.
use anat_core::regressor::Params;
use anat_core::{friction, rnea, Data, Model};
use anat_ident::*;
use nalgebra::{DMatrix, DVector, SVector};

/// Torques of `model` along a sum of sines per joint (amplitude 0 freezes a
/// joint), sampled directly: no filtering error.
fn samples(model: &Model<5>, amp: [f64; 5], n: usize) -> Processed {
    let mut p = Processed {
        t: vec![],
        q: DMatrix::zeros(n, 5),
        qd: DMatrix::zeros(n, 5),
        qdd: DMatrix::zeros(n, 5),
        tau: DMatrix::zeros(n, 5),
    };
    let mut d = Data::new(model);
    for k in 0..n {
        let t = k as f64 * 0.01;
        p.t.push(t);
        let mut q = SVector::<f64, 5>::zeros();
        let mut v = SVector::<f64, 5>::zeros();
        let mut a = SVector::<f64, 5>::zeros();
        for j in 0..5 {
            for (h, w) in [(1.0, 0.7 + 0.3 * j as f64), (0.5, 2.1 + 0.2 * j as f64)] {
                let s = amp[j] * h;
                q[j] += s * (w * t).sin();
                v[j] += s * w * (w * t).cos();
                a[j] -= s * w * w * (w * t).sin();
            }
        }
        q[0] *= 0.1;
        v[0] *= 0.1;
        a[0] *= 0.1;
        let tau = *rnea(model, &mut d, &q, &v, &a) + friction::total(model, &v, 1e-3);
        p.q.set_row(k, &q.transpose());
        p.qd.set_row(k, &v.transpose());
        p.qdd.set_row(k, &a.transpose());
        p.tau.set_row(k, &tau.transpose());
    }
    p
}

fn beta_of(base: &BaseParams, m: &Model<5>) -> DVector<f64> {
    let mut pi = vec![0.0; Params::<5>::LEN];
    Params::from_model(m).write_to(&mut pi).unwrap();
    base.project(&DVector::from_vec(pi))
}

#[test]
fn noise_free_torques_give_the_base_parameters_exactly() {
    let model = Model::<5>::anat();
    let base = BaseParams::find(&model, &BaseConfig::default()).unwrap();
    let s = samples(&model, [1.0; 5], 400);
    let (w, y) = stack(&model, &s, 1e-3).unwrap();
    let truth = beta_of(&base, &model);
    for weighted in [false, true] {
        let est = estimate(
            &base.base_columns(&w),
            &y,
            &base,
            DEFAULT_CONDITION_LIMIT,
            weighted,
        )
        .unwrap();
        for k in 0..base.len() {
            // Some base parameters are 0 in the nominal (centres on the x axis).
            let scale = truth[k].abs().max(1e-3);
            let e = (est.beta[k] - truth[k]).abs() / scale;
            assert!(e < 1e-8, "{} (weighted {weighted}): {e:e}", est.names[k]);
            assert!(
                est.std[k] < 1e-8 * scale,
                "{}: σ {:e}",
                est.names[k],
                est.std[k]
            );
        }
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "20 least-squares fits of 1500 rows; slow unoptimised: run `cargo test --release`"
)]
fn standard_deviations_follow_the_noise() {
    // Gaussian noise of σ = 0.01 on every torque: the residual RMS comes back
    // as σ, and the spread of the estimates over 20 noise draws matches the
    // reported standard deviations.
    let model = Model::<5>::anat();
    let base = BaseParams::find(&model, &BaseConfig::default()).unwrap();
    let s = samples(&model, [1.0; 5], 300);
    let (w, y0) = stack(&model, &s, 1e-3).unwrap();
    let wb = base.base_columns(&w);
    let mut rng = anat_core::rng::SplitMix64::new(3);
    const DRAWS: usize = 20;
    let mut draws = Vec::new();
    let mut reported = DVector::zeros(base.len());
    for _ in 0..DRAWS {
        let y = DVector::from_fn(y0.len(), |i, _| y0[i] + 0.01 * rng.normal());
        let est = estimate(&wb, &y, &base, DEFAULT_CONDITION_LIMIT, false).unwrap();
        for r in &est.residual_rms {
            assert!((r / 0.01 - 1.0).abs() < 0.1, "residual RMS {r}");
        }
        reported = est.std.clone();
        draws.push(est.beta);
    }
    let mean = draws.iter().fold(DVector::zeros(base.len()), |a, b| a + b) / DRAWS as f64;
    for k in 0..base.len() {
        let sd = (draws.iter().map(|b| (b[k] - mean[k]).powi(2)).sum::<f64>() / (DRAWS - 1) as f64)
            .sqrt();
        let ratio = sd / reported[k];
        assert!(
            (0.5..1.6).contains(&ratio),
            "{}: empirical/reported σ = {ratio}",
            base.names[k]
        );
    }
}

#[test]
fn frozen_joints_are_named_as_unidentifiable() {
    let model = Model::<5>::anat();
    let base = BaseParams::find(&model, &BaseConfig::default()).unwrap();
    let s = samples(&model, [1.0, 1.0, 1.0, 0.0, 0.0], 300);
    let (w, y) = stack(&model, &s, 1e-3).unwrap();
    match estimate(
        &base.base_columns(&w),
        &y,
        &base,
        DEFAULT_CONDITION_LIMIT,
        true,
    ) {
        Err(IdentError::PoorExcitation {
            condition,
            unidentifiable,
            ..
        }) => {
            assert!(condition > DEFAULT_CONDITION_LIMIT);
            // Joints 4 and 5 never move: their drive columns (q̇, sign q̇, q̈) are
            // zero. Their bodies still ride on joints 1–3, so nothing else is lost.
            let mut got = unidentifiable.clone();
            got.sort();
            assert_eq!(got, ["fc_4", "fc_5", "fv_4", "fv_5", "ia_4", "ia_5"]);
        }
        other => panic!("expected PoorExcitation, got {other:?}"),
    }
}

#[test]
fn nan_rows_are_reported_with_row_and_joint() {
    let model = Model::<5>::anat();
    let mut s = samples(&model, [1.0; 5], 50);
    s.qdd[(7, 2)] = f64::NAN;
    match stack(&model, &s, 1e-3) {
        Err(IdentError::NonFinite { row, joint, .. }) => assert_eq!((row, joint), (8, 3)),
        other => panic!("expected NonFinite, got {other:?}"),
    }
}

fn exact_estimate(base: &BaseParams, beta: DVector<f64>) -> Estimate {
    estimate_with_std(base, beta, 1e-6)
}

fn estimate_with_std(base: &BaseParams, beta: DVector<f64>, rel: f64) -> Estimate {
    let nb = base.len();
    Estimate {
        names: base.names.clone(),
        std: beta.map(|b| rel * b.abs().max(1e-3)),
        rel_std_percent: DVector::repeat(nb, 1e-4),
        beta,
        residual_rms: vec![0.0; 5],
        sigma_joint: vec![0.0; 5],
        condition: 1.0,
        weighted: false,
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "two Levenberg-Marquardt fits of 65 parameters; slow unoptimised: run `cargo test --release`"
)]
fn physical_fit_reproduces_feasible_base_parameters() {
    let nominal = Model::<5>::anat();
    let base = BaseParams::find(&nominal, &BaseConfig::default()).unwrap();
    // The nominal's own base parameters: the nominal is the answer.
    let fit = physical_fit(
        &nominal,
        &base,
        &exact_estimate(&base, beta_of(&base, &nominal)),
        &PhysicalConfig::default(),
    )
    .unwrap();
    let p0 = Params::from_model(&nominal);
    for i in 0..5 {
        let e = (fit.params.inertial[i] - p0.inertial[i]).norm() / p0.inertial[i].norm();
        assert!(e < 1e-6, "body {}: moved {e:e} from the nominal", i + 1);
    }
    // A heavier arm (+20 % on bodies 3–5): matched to the σ floor, consistent.
    let heavy = nominal
        .with_scaled_inertia(&SVector::from([0.0, 0.0, 0.2, 0.2, 0.2]))
        .unwrap();
    let target = beta_of(&base, &heavy);
    let fit = physical_fit(
        &nominal,
        &base,
        &exact_estimate(&base, target.clone()),
        &PhysicalConfig::default(),
    )
    .unwrap();
    assert!(is_consistent(&fit.params));
    assert!(
        fit.max_base_misfit_rel < 1e-5,
        "misfit {:e}",
        fit.max_base_misfit_rel
    );
    let got = beta_of(&base, &fit.model);
    for k in 0..base.len() {
        assert!(
            (got[k] - target[k]).abs() <= 1e-5 * target[k].abs(),
            "{}",
            base.names[k]
        );
    }
}

#[test]
fn infeasible_base_parameters_give_a_consistent_model_and_a_reported_misfit() {
    let nominal = Model::<5>::anat();
    let base = BaseParams::find(&nominal, &BaseConfig::default()).unwrap();
    let mut beta = beta_of(&base, &nominal);
    // Body 5 turns only about z: I_zz_5 (about its joint) alone is a base
    // parameter, and no body has a negative moment.
    let k = base.names.iter().position(|n| n == "I_zz_5").unwrap();
    beta[k] = -1e-3;
    let est = estimate_with_std(&base, beta.clone(), 1e-3);
    let fit = physical_fit(&nominal, &base, &est, &PhysicalConfig::default()).unwrap();
    assert!(is_consistent(&fit.params));
    assert!(fit.params.inertial[4][9] > 0.0);
    assert!(
        fit.max_base_misfit_sigma > 1.0,
        "a negative moment cannot be matched"
    );
    // The infeasible one carries the largest misfit; the others give way less
    // (the regrouped masses tie I_zz_5 to the first moments of bodies 3–5).
    let got = beta_of(&base, &fit.model);
    let misfit_k = (got[k] - beta[k]).abs() / est.std[k];
    for j in 0..base.len() {
        if j != k {
            let m = (got[j] - beta[j]).abs() / est.std[j];
            assert!(
                m < misfit_k,
                "{}: {} vs {} ({m:.2} σ)",
                base.names[j],
                got[j],
                beta[j]
            );
        }
    }
}
