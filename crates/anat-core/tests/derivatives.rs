//! Analytical derivatives of inverse and forward dynamics against central
//! finite differences of `rnea` / `aba` (+ the friction functions) on random
//! chains and trees, and against Pinocchio's `computeRNEADerivatives` /
//! `computeABADerivatives` on the Panda, the UR5 and the ANAT.
mod common;
use anat_core::derivatives::{aba_derivatives, rnea_derivatives, DerivativesData, Friction};
use anat_core::{aba, crba, friction, rnea, Data, Model};
use common::*;
use nalgebra::{SMatrix, SVector};

/// Central-difference step.
const H: f64 = 1e-6;

/// Inverse dynamics with friction, from the plain kernels.
fn tau_of<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    fr: Friction,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    a: &SVector<f64, N>,
) -> SVector<f64, N> {
    *rnea(m, d, q, v, a) + friction_of(m, fr, v)
}

fn friction_of<const N: usize>(m: &Model<N>, fr: Friction, v: &SVector<f64, N>) -> SVector<f64, N> {
    match fr {
        Friction::None => SVector::zeros(),
        Friction::Viscous => friction::viscous(m, v),
        Friction::ViscousCoulomb { v_eps } => friction::total(m, v, v_eps),
    }
}

/// Forward dynamics with friction, from the plain kernels.
fn ddq_of<const N: usize>(
    m: &Model<N>,
    d: &mut Data<N>,
    fr: Friction,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    tau: &SVector<f64, N>,
) -> SVector<f64, N> {
    *aba(m, d, q, v, &(tau - friction_of(m, fr, v)))
}

/// Column k of the central difference of `f` along `e_k`, for every k.
fn central<const N: usize>(
    x: &SVector<f64, N>,
    mut f: impl FnMut(&SVector<f64, N>) -> SVector<f64, N>,
) -> SMatrix<f64, N, N> {
    let mut j = SMatrix::<f64, N, N>::zeros();
    for k in 0..N {
        let (mut xp, mut xm) = (*x, *x);
        xp[k] += H;
        xm[k] -= H;
        j.set_column(k, &((f(&xp) - f(&xm)) / (2.0 * H)));
    }
    j
}

fn check_fd<const N: usize>(model: &Model<N>, seed: u64, fr: Friction) {
    let mut r = rng(seed);
    let mut d = Data::new(model);
    let mut dd = DerivativesData::new(model);
    for _ in 0..3 {
        let (q, v, a) = (randn::<N>(&mut r), randn::<N>(&mut r), randn::<N>(&mut r));
        rnea_derivatives(model, &mut d, &mut dd, &q, &v, &a, fr);
        let cases = [
            (
                "tau",
                rel_err(&dd.tau, &tau_of(model, &mut d, fr, &q, &v, &a)),
            ),
            (
                "dtau_dq",
                rel_err(
                    &dd.dtau_dq,
                    &central(&q, |x| tau_of(model, &mut d, fr, x, &v, &a)),
                ),
            ),
            (
                "dtau_dv",
                rel_err(
                    &dd.dtau_dv,
                    &central(&v, |x| tau_of(model, &mut d, fr, &q, x, &a)),
                ),
            ),
            (
                "dtau_da",
                rel_err(
                    &dd.mass_matrix,
                    &central(&a, |x| tau_of(model, &mut d, fr, &q, &v, x)),
                ),
            ),
        ];
        for (what, e) in cases {
            assert!(e < 1e-6, "seed {seed}, {fr:?}: {what} relative error {e:e}");
        }
        let tau = randn::<N>(&mut r) * 5.0;
        aba_derivatives(model, &mut d, &mut dd, &q, &v, &tau, fr).unwrap();
        let cases = [
            (
                "ddq",
                rel_err(&dd.ddq, &ddq_of(model, &mut d, fr, &q, &v, &tau)),
            ),
            (
                "ddq_dq",
                rel_err(
                    &dd.ddq_dq,
                    &central(&q, |x| ddq_of(model, &mut d, fr, x, &v, &tau)),
                ),
            ),
            (
                "ddq_dv",
                rel_err(
                    &dd.ddq_dv,
                    &central(&v, |x| ddq_of(model, &mut d, fr, &q, x, &tau)),
                ),
            ),
            (
                "ddq_dtau",
                rel_err(
                    &dd.minv,
                    &central(&tau, |x| ddq_of(model, &mut d, fr, &q, &v, x)),
                ),
            ),
        ];
        for (what, e) in cases {
            assert!(e < 1e-6, "seed {seed}, {fr:?}: {what} relative error {e:e}");
        }
    }
}

/// The rigid body alone, then with armature and each friction model.
fn check_fd_all<const N: usize>(model: &Model<N>, seed: u64) {
    let arm = model
        .with_armature(SVector::from_fn(|i, _| 0.05 * (i + 1) as f64))
        .unwrap();
    check_fd(model, seed, Friction::None);
    check_fd(&arm, seed + 1, Friction::Viscous);
    // v_eps large enough that the tanh is resolved by the step.
    check_fd(&arm, seed + 2, Friction::ViscousCoulomb { v_eps: 0.3 });
}

#[test]
fn derivatives_equal_finite_differences_on_random_chains_and_trees() {
    check_fd_all(&random_model::<1>(1, true), 2);
    check_fd_all(&random_model::<7>(3, true), 4);
    let (t6, t9) = (random_model::<6>(5, false), random_model::<9>(7, false));
    // Trees indeed: uncoupled joints (zero blocks) are exercised.
    assert!((1..6).any(|i| t6.parents()[i] != i - 1));
    assert!((1..9).any(|i| t9.parents()[i] != i - 1));
    check_fd_all(&t6, 6);
    check_fd_all(&t9, 8);
    // Inertias in principal axes take their own rotation path.
    check_fd_all(&random_model_with::<7>(9, true, true), 10);
    check_fd_all(&random_model_with::<8>(11, false, true), 12);
    check_fd_all(&Model::<5>::anat(), 13);
}

/// `∂τ/∂q̈` is the CRBA mass matrix and `∂q̈/∂τ` its inverse (independent kernels).
#[test]
fn mass_blocks_agree_with_crba() {
    let model = random_model::<8>(21, false)
        .with_armature(SVector::repeat(0.02))
        .unwrap();
    let mut r = rng(22);
    let mut d = Data::new(&model);
    let mut dd = DerivativesData::new(&model);
    for _ in 0..5 {
        let (q, v, tau) = (randn::<8>(&mut r), randn::<8>(&mut r), randn::<8>(&mut r));
        aba_derivatives(&model, &mut d, &mut dd, &q, &v, &tau, Friction::Viscous).unwrap();
        let m = *crba(&model, &mut d, &q);
        assert!(rel_err(&dd.mass_matrix, &m) < 1e-12);
        assert!((dd.minv * m - SMatrix::<f64, 8, 8>::identity()).norm() < 1e-9);
    }
}

#[test]
fn singular_mass_matrix_is_an_error() {
    // A massless chain with no armature has M = 0.
    let mut model = random_model::<3>(31, true);
    model = model.with_scaled_inertia(&SVector::repeat(-1.0)).unwrap();
    let mut d = Data::new(&model);
    let mut dd = DerivativesData::new(&model);
    let z = SVector::<f64, 3>::zeros();
    let err = aba_derivatives(&model, &mut d, &mut dd, &z, &z, &z, Friction::None).unwrap_err();
    assert!(
        matches!(
            err,
            anat_core::Error::Singular {
                what: "mass matrix",
                ..
            }
        ),
        "{err:?}"
    );
}

/// Pinocchio's `computeRNEADerivatives` / `computeABADerivatives` on the
/// fixture robots, with the fixture's armature (no friction: Pinocchio has none).
fn check_pinocchio<const N: usize>(robot: &str) {
    let fx = fixture(&format!("derivatives_{robot}"));
    let model: Model<N> = fx.urdf.build().unwrap();
    let model = model.with_armature(sv(&fx.json["armature"])).unwrap();
    let mut d = Data::new(&model);
    let mut dd = DerivativesData::new(&model);
    let samples = fx.json["samples"].as_array().unwrap();
    assert!(samples.len() >= 20);
    let mut worst = 0.0f64;
    for (k, s) in samples.iter().enumerate() {
        let (q, v) = (sv::<N>(&s["q"]), sv::<N>(&s["v"]));
        rnea_derivatives(
            &model,
            &mut d,
            &mut dd,
            &q,
            &v,
            &sv(&s["a"]),
            Friction::None,
        );
        let mut errs = vec![
            ("dtau_dq", rel_err(&dd.dtau_dq, &mat(&s["dtau_dq"]))),
            ("dtau_dv", rel_err(&dd.dtau_dv, &mat(&s["dtau_dv"]))),
        ];
        aba_derivatives(
            &model,
            &mut d,
            &mut dd,
            &q,
            &v,
            &sv(&s["tau"]),
            Friction::None,
        )
        .unwrap();
        errs.extend([
            ("ddq", rel_err(&dd.ddq, &sv(&s["ddq"]))),
            ("ddq_dq", rel_err(&dd.ddq_dq, &mat(&s["ddq_dq"]))),
            ("ddq_dv", rel_err(&dd.ddq_dv, &mat(&s["ddq_dv"]))),
            ("minv", rel_err(&dd.minv, &mat(&s["minv"]))),
        ]);
        for (what, e) in errs {
            assert!(e < 1e-9, "{robot} sample {k}: {what} relative error {e:e}");
            worst = worst.max(e);
        }
    }
    println!("{robot}: worst relative error vs Pinocchio {worst:.1e}");
}

#[test]
fn panda_derivatives_match_pinocchio() {
    check_pinocchio::<7>("panda");
}

#[test]
fn ur5_derivatives_match_pinocchio() {
    check_pinocchio::<6>("ur5");
}

#[test]
fn anat_derivatives_match_pinocchio() {
    check_pinocchio::<5>("anat");
}
