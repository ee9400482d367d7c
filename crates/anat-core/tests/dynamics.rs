//! Dynamics against Pinocchio fixtures and analytic identities.
mod common;
use anat_core::solve::MassFactor;
use anat_core::{aba, coriolis_matrix, crba, gravity_torque, modified_rnea, rnea, Data, Model};
use common::*;
use nalgebra::{SMatrix, SVector};

fn check_fixture<const N: usize>(robot: &str) {
    let fx = fixture(robot);
    let model: Model<N> = fx.urdf.build().unwrap();
    let mut d = Data::new(&model);
    let mut worst = [0.0f64; 6];
    let samples = fx.json["samples"].as_array().unwrap();
    assert!(samples.len() >= 200);
    for s in samples {
        let q: SVector<f64, N> = sv(&s["q"]);
        let v: SVector<f64, N> = sv(&s["v"]);
        let a: SVector<f64, N> = sv(&s["a"]);
        let w: SVector<f64, N> = sv(&s["w"]);
        let tau: SVector<f64, N> = sv(&s["tau"]);
        let errs = [
            rel_err(rnea(&model, &mut d, &q, &v, &a), &sv(&s["rnea"])),
            rel_err(
                modified_rnea(&model, &mut d, &q, &v, &w, &a),
                &sv(&s["mrnea"]),
            ),
            rel_err(
                coriolis_matrix(&model, &mut d, &q, &v),
                &mat::<N, N>(&s["coriolis_matrix"]),
            ),
            rel_err(
                gravity_torque(&model, &mut d, &q),
                &sv(&s["gravity_torque"]),
            ),
            rel_err(crba(&model, &mut d, &q), &mat::<N, N>(&s["mass_matrix"])),
            rel_err(aba(&model, &mut d, &q, &v, &tau), &sv(&s["aba"])),
        ];
        for (w, e) in worst.iter_mut().zip(errs) {
            *w = w.max(e);
        }
    }
    let names = [
        "rnea",
        "modified rnea",
        "coriolis",
        "gravity",
        "crba",
        "aba",
    ];
    for (n, e) in names.iter().zip(worst) {
        assert!(e <= 1e-10, "{robot}: {n} relative error {e:e}");
    }
}

#[test]
fn panda_dynamics_match_pinocchio() {
    check_fixture::<7>("panda");
}
#[test]
fn ur5_dynamics_match_pinocchio() {
    check_fixture::<6>("ur5");
}
#[test]
fn anat_dynamics_match_pinocchio() {
    check_fixture::<5>("anat");
    check_fixture::<5>("anat_q6");
}

fn identities<const N: usize>(model: &Model<N>, seed: u64) {
    let mut r = rng(seed);
    let mut d = Data::new(model);
    for _ in 0..40 {
        let q = randn::<N>(&mut r);
        let v = randn::<N>(&mut r);
        let a = randn::<N>(&mut r);
        let w = randn::<N>(&mut r);
        let m = *crba(model, &mut d, &q);
        // Symmetric positive definite.
        assert!((m - m.transpose()).norm() < 1e-12 * m.norm());
        assert!(MassFactor::new(&m).is_ok(), "M not PD");
        let c = *coriolis_matrix(model, &mut d, &q, &v);
        let g = *gravity_torque(model, &mut d, &q);
        // RNEA = M a + C v + G, and the modified form with two velocities.
        let tau = *rnea(model, &mut d, &q, &v, &a);
        assert!((tau - (m * a + c * v + g)).norm() < 1e-9 * (1.0 + tau.norm()));
        let tm = *modified_rnea(model, &mut d, &q, &v, &w, &a);
        assert!((tm - (m * a + c * w + g)).norm() < 1e-9 * (1.0 + tm.norm()));
        // ABA inverts RNEA, and agrees with the Cholesky solve.
        let qdd = *aba(model, &mut d, &q, &v, &tau);
        assert!(
            (qdd - a).norm() < 1e-8 * (1.0 + a.norm()),
            "ABA {qdd} vs {a}"
        );
        let f = MassFactor::new(&m).unwrap();
        assert!((f.solve(&(tau - c * v - g)) - a).norm() < 1e-8 * (1.0 + a.norm()));
        // Ṁ − 2C skew-symmetric (Ṁ by central differences along v).
        let h = 1e-6;
        let mp = *crba(model, &mut d, &(q + v * h));
        let mm = *crba(model, &mut d, &(q - v * h));
        let mdot = (mp - mm) / (2.0 * h);
        let n: SMatrix<f64, N, N> = mdot - c * 2.0;
        assert!(
            (n + n.transpose()).norm() < 1e-6 * (1.0 + mdot.norm()),
            "Ṁ − 2C not skew: {:e}",
            (n + n.transpose()).norm()
        );
    }
}

#[test]
fn identities_hold_on_random_chains_and_trees() {
    identities(&Model::<5>::anat(), 10);
    identities(&random_model::<7>(11, true), 12);
    identities(&random_model::<6>(13, false), 14);
    identities(&random_model::<10>(15, false), 16);
    identities(&random_model::<1>(17, false), 18);
    // CRBA's principal-axes path (every inertia diagonal in its body frame).
    identities(&random_model_with::<7>(19, true, true), 20);
    identities(&random_model_with::<8>(21, false, true), 22);
}

/// Free motion (τ = 0, no friction, gravity off) conserves kinetic energy, and
/// with τ ≠ 0 the energy rate equals q̇ᵀ(τ − G). RK4 in small steps.
#[test]
fn kinetic_energy_rate_equals_power_of_applied_torque() {
    fn check<const N: usize>(model: &Model<N>, seed: u64) {
        let mut r = rng(seed);
        let mut d = Data::new(model);
        let ke = |d: &mut Data<N>, q: &SVector<f64, N>, v: &SVector<f64, N>| {
            0.5 * (v.transpose() * crba(model, d, q) * v)[0]
        };
        for _ in 0..10 {
            let q = randn::<N>(&mut r);
            let v = randn::<N>(&mut r);
            let tau = randn::<N>(&mut r);
            let g = *gravity_torque(model, &mut d, &q);
            let power = v.dot(&(tau - g));
            // d/dt KE along the exact trajectory at t = 0 via a small central step.
            let h = 1e-5;
            let mut states = [(q, v); 2];
            for (k, dt) in [h, -h].iter().enumerate() {
                let f = |d: &mut Data<N>, q: &SVector<f64, N>, v: &SVector<f64, N>| {
                    *aba(model, d, q, v, &tau)
                };
                let k1v = f(&mut d, &q, &v);
                let k1q = v;
                let k2v = f(&mut d, &(q + k1q * (dt / 2.0)), &(v + k1v * (dt / 2.0)));
                let k2q = v + k1v * (dt / 2.0);
                let k3v = f(&mut d, &(q + k2q * (dt / 2.0)), &(v + k2v * (dt / 2.0)));
                let k3q = v + k2v * (dt / 2.0);
                let k4v = f(&mut d, &(q + k3q * *dt), &(v + k3v * *dt));
                let k4q = v + k3v * *dt;
                states[k] = (
                    q + (k1q + k2q * 2.0 + k3q * 2.0 + k4q) * (dt / 6.0),
                    v + (k1v + k2v * 2.0 + k3v * 2.0 + k4v) * (dt / 6.0),
                );
            }
            let rate = (ke(&mut d, &states[0].0, &states[0].1)
                - ke(&mut d, &states[1].0, &states[1].1))
                / (2.0 * h);
            assert!(
                (rate - power).abs() < 1e-5 * (1.0 + power.abs()),
                "dKE/dt {rate} vs q̇ᵀ(τ − G) {power}"
            );
        }
    }
    check(&Model::<5>::anat(), 20);
    check(&random_model::<7>(21, false), 22);
}
