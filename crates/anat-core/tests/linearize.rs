//! The closed loop linearised (`anat_core::linearize`) and the eigenvalue
//! routine it uses (`anat_core::eigen`), each against an independent
//! reference: spectra built by similarity from known eigenvalues, finite
//! differences of the real simulator's closed-loop step, and simulations
//! that decay or grow as the spectral radius says.
mod common;
use anat_core::control::registry;
use anat_core::derivatives::{rnea_derivatives, DerivativesData, Friction};
use anat_core::eigen::{eigenvalues, Spectrum, SquareMatrix, MAX_STATE};
use anat_core::linearize::{largest_stable, Linearizer, StableLimit};
use anat_core::sim::{SimConfig, Simulator};
use anat_core::{aba, Controller, Data, Error, Law, LawParams, Model};
use common::*;
use nalgebra::{DMatrix, SVector};
use rand::Rng;

// ---------------------------------------------------------------- eigenvalues

/// Sorted (re, im) pairs, for comparing spectra.
fn sorted(mut v: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    v.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    v
}

fn spectrum_of(a: &DMatrix<f64>) -> Vec<(f64, f64)> {
    let n = a.nrows();
    let rows: Vec<f64> = (0..n)
        .flat_map(|i| (0..n).map(move |j| (i, j)))
        .map(|(i, j)| a[(i, j)])
        .collect();
    let mut m = SquareMatrix::from_row_slice(n, &rows).unwrap();
    let mut s = Spectrum::default();
    eigenvalues(&mut m, &mut s).unwrap();
    assert_eq!(s.len(), n);
    sorted((0..n).map(|k| s.get(k)).collect())
}

/// Largest distance between two spectra matched in sorted order (each
/// eigenvalue of `want` to its nearest unused one of `got`).
fn spectrum_error(got: &[(f64, f64)], want: &[(f64, f64)]) -> f64 {
    let mut used = vec![false; got.len()];
    let mut worst: f64 = 0.0;
    for w in want {
        let (k, d) = got
            .iter()
            .enumerate()
            .filter(|(k, _)| !used[*k])
            .map(|(k, g)| (k, ((g.0 - w.0).powi(2) + (g.1 - w.1).powi(2)).sqrt()))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .unwrap();
        used[k] = true;
        worst = worst.max(d);
    }
    worst
}

/// A matrix `T D T⁻¹` with `D` block diagonal: real eigenvalues and 2×2
/// blocks `[[a, b], [−b, a]]` (eigenvalues `a ± ib`), `T` random. Returns it
/// and the eigenvalues put in.
fn with_known_spectrum(n: usize, seed: u64, scale: f64) -> (DMatrix<f64>, Vec<(f64, f64)>) {
    let mut r = rng(seed);
    let mut d = DMatrix::zeros(n, n);
    let mut want = Vec::new();
    let mut k = 0;
    while k < n {
        let a = r.random_range(-1.0..1.0) * scale;
        if k + 1 < n && r.random_bool(0.5) {
            let b = r.random_range(0.1..1.0) * scale;
            d[(k, k)] = a;
            d[(k + 1, k + 1)] = a;
            d[(k, k + 1)] = b;
            d[(k + 1, k)] = -b;
            want.push((a, b));
            want.push((a, -b));
            k += 2;
        } else {
            d[(k, k)] = a;
            want.push((a, 0.0));
            k += 1;
        }
    }
    // Well conditioned: identity plus a random matrix of norm below 1/2.
    let mut t = DMatrix::<f64>::identity(n, n);
    let e = DMatrix::from_fn(n, n, |_, _| r.random_range(-1.0..1.0)) * (0.4 / n as f64);
    t += e;
    let ti = t.clone().try_inverse().unwrap();
    (&t * d * ti, want)
}

#[test]
fn eigenvalues_of_similar_matrices_are_the_ones_put_in() {
    for n in [1, 2, 3, 5, 8, 10, 13, 20, 31, 40, MAX_STATE] {
        for seed in 0..4 {
            let (a, want) = with_known_spectrum(n, 100 * n as u64 + seed, 3.0);
            let got = spectrum_of(&a);
            let err = spectrum_error(&got, &want);
            assert!(err < 1e-10, "n = {n}, seed {seed}: error {err:e}");
        }
    }
}

#[test]
fn eigenvalues_survive_bad_scaling() {
    // D⁻¹ A D with D spanning 8 decades has A's eigenvalues; unbalanced, the
    // rounding would be relative to the 10⁸ entries.
    let n = 12;
    let (a, want) = with_known_spectrum(n, 7, 1.0);
    let dv: Vec<f64> = (0..n)
        .map(|i| 10f64.powf(-4.0 + 8.0 * i as f64 / (n - 1) as f64))
        .collect();
    let b = DMatrix::from_fn(n, n, |i, j| a[(i, j)] * dv[j] / dv[i]);
    let err = spectrum_error(&spectrum_of(&b), &want);
    assert!(err < 1e-9, "error {err:e}");
}

#[test]
fn eigenvalues_of_structured_matrices() {
    // Triangular: the diagonal.
    let n = 9;
    let tri = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            i as f64 - 4.0
        } else if j > i {
            (i + 2 * j) as f64 * 0.3
        } else {
            0.0
        }
    });
    let want: Vec<(f64, f64)> = (0..n).map(|i| (i as f64 - 4.0, 0.0)).collect();
    assert!(spectrum_error(&spectrum_of(&tri), &want) < 1e-12);
    // Companion matrix of (x − 1)(x − 2)…(x − 6): roots 1 … 6.
    let mut c = vec![1.0];
    for r in 1..=6 {
        let mut next = vec![0.0; c.len() + 1];
        for (k, ck) in c.iter().enumerate() {
            next[k] += ck;
            next[k + 1] -= ck * r as f64;
        }
        c = next;
    }
    let m = c.len() - 1;
    let comp = DMatrix::from_fn(m, m, |i, j| {
        if i == 0 {
            -c[j + 1]
        } else if i == j + 1 {
            1.0
        } else {
            0.0
        }
    });
    let want: Vec<(f64, f64)> = (1..=6).map(|r| (r as f64, 0.0)).collect();
    let err = spectrum_error(&spectrum_of(&comp), &want);
    assert!(err < 1e-8, "companion: {err:e}");
    // A cyclic permutation: the n-th roots of unity (all of modulus 1, a
    // case the standard shift does not resolve without the exceptional one).
    let n = 7;
    let perm = DMatrix::from_fn(n, n, |i, j| if (i + 1) % n == j { 1.0 } else { 0.0 });
    let want: Vec<(f64, f64)> = (0..n)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / n as f64;
            (a.cos(), a.sin())
        })
        .collect();
    let err = spectrum_error(&spectrum_of(&perm), &want);
    assert!(err < 1e-12, "permutation: {err:e}");
    // Zero matrix and a 2×2 Jordan block (defective: accuracy √ε).
    assert!(spectrum_of(&DMatrix::zeros(5, 5))
        .iter()
        .all(|e| e.0 == 0.0 && e.1 == 0.0));
    let j = DMatrix::from_row_slice(2, 2, &[0.5, 1.0, 0.0, 0.5]);
    assert!(spectrum_error(&spectrum_of(&j), &[(0.5, 0.0), (0.5, 0.0)]) < 1e-7);
}

/// The continuous closed loop of computed torque on the ANAT (`realistic`
/// preset, t = 13.261 s of the rectangle): four near-double poles at −20 1/s,
/// which took the QR iteration more sweeps than a fixed 60 per eigenvalue.
/// Reference: LAPACK `dgeev` through numpy 2 (`numpy.linalg.eigvals`).
#[test]
fn eigenvalues_of_a_clustered_closed_loop() {
    #[rustfmt::skip]
    let rows = [0.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,0.0,1.0,-399.99999999996527,0.0,0.0,0.0,0.0,-474.7826086957237,0.0,0.0,0.0,0.0,0.0,-400.0000000000012,0.06546889420304552,0.06675729686049639,0.04859686318143715,0.0,-40.00700468079472,-3.7461700408414345e-13,-7.837758220219371e-13,-3.6404212977458883e-13,0.0,5.684341886080802e-14,-400.06041302133355,0.0081646077810852,0.019218750109492047,0.0,0.006843185910382021,-40.000000000000405,1.1850243009092765e-12,1.6665002711135912e-12,0.0,2.4300561562995426e-12,-0.0026213413358908027,-400.0548601788532,-0.002825833837023374,0.0,0.0005503552695004799,-2.580158309228864e-13,-39.999999999998984,-5.5011550870176507e-14,0.0,-7.105427357601002e-13,0.012360988991437886,-0.004812293464990999,-400.0136801540753,0.0,-0.001180472807660593,1.3369305662536135e-12,-1.0231815394945443e-12,-40.00000000000203];
    let a = DMatrix::from_row_slice(10, 10, &rows);
    let want = [
        (-0.843991152426895, 0.0),
        (-473.9386175432967, 0.0),
        (-20.283389517728047, 0.0),
        (-19.723820006003706, 0.0),
        (-20.111633655336387, 0.0),
        (-19.88794700005852, 0.0),
        (-20.000115651795493, 0.16117145154200088),
        (-20.000115651795493, -0.16117145154200088),
        (-19.99999159903926, 0.2316472750521207),
        (-19.99999159903926, -0.2316472750521207),
    ];
    let err = spectrum_error(&spectrum_of(&a), &want);
    assert!(err < 1e-7, "error {err:e}");
}

#[test]
fn eigenvalue_inputs_are_checked() {
    assert!(matches!(
        SquareMatrix::zeros(0),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        SquareMatrix::zeros(MAX_STATE + 1),
        Err(Error::OutOfRange { .. })
    ));
    assert!(matches!(
        SquareMatrix::from_row_slice(2, &[1.0; 3]),
        Err(Error::DimensionMismatch { .. })
    ));
    let mut m = SquareMatrix::from_row_slice(2, &[1.0, f64::NAN, 0.0, 1.0]).unwrap();
    assert!(matches!(
        eigenvalues(&mut m, &mut Spectrum::default()),
        Err(Error::NonFinite { index: 1, .. })
    ));
}

// -------------------------------------------------------------- linearisation

/// Everything the simulator does that is differentiable: RK4, hold, the
/// velocity filter, smooth Coulomb friction; no quantisation, noise or
/// saturation.
fn smooth_cfg(filter: bool) -> SimConfig {
    SimConfig {
        velocity_cutoff_hz: filter.then_some(100.0),
        coulomb: true,
        coulomb_v_eps: 0.05,
        ..SimConfig::ideal()
    }
}

fn anat_point() -> (SVector<f64, 5>, SVector<f64, 5>, SVector<f64, 5>) {
    (
        SVector::from([0.01, 0.45, 0.3, 0.6, 0.35]),
        SVector::from([0.02, -0.3, 0.2, 0.25, -0.4]),
        SVector::from([0.1, 0.5, -0.8, 0.3, 0.6]),
    )
}

/// One closed-loop control period of the real simulator from state
/// `z = (q, v[, q_prev, v_f])`: measure, law, step. Returns the next `z`.
fn closed_loop_step(
    model: &Model<5>,
    cfg: SimConfig,
    ctrl: &mut dyn Controller<5>,
    z: &[f64],
    des: &(SVector<f64, 5>, SVector<f64, 5>, SVector<f64, 5>),
) -> Vec<f64> {
    let n = 5;
    let part = |k: usize| SVector::<f64, 5>::from_column_slice(&z[k * n..(k + 1) * n]);
    let mut sim = Simulator::new(model, cfg, part(0)).unwrap();
    sim.set_state(part(0), part(1));
    if z.len() == 4 * n {
        sim.set_estimator(part(2), part(3));
    }
    let meas = sim.measure();
    let tau = ctrl
        .update(&meas.q, &meas.v, &des.0, &des.1, &des.2)
        .unwrap()
        .tau;
    sim.step(&tau).unwrap();
    let mut out: Vec<f64> = sim.q().iter().chain(sim.v().iter()).copied().collect();
    if z.len() == 4 * n {
        out.extend(meas.q.iter().chain(meas.v.iter()));
    }
    out
}

#[test]
fn transition_matches_finite_differences_of_the_simulator() {
    let model = Model::<5>::anat();
    let params = LawParams::defaults(&model).unwrap();
    let des = anat_point();
    for filter in [false, true] {
        let mut cfg = smooth_cfg(filter);
        cfg.mismatch = 0.2;
        for law in Law::ALL {
            let mut ctrl = registry::build(law, &model, &params).unwrap();
            let mut lin = Linearizer::new(&model, cfg).unwrap();
            lin.linearize(&mut ctrl, &des.0, &des.1, &des.2).unwrap();
            let phi = lin.transition();
            let n = phi.dim();
            assert_eq!(n, if filter { 20 } else { 10 });
            // The nominal state: on the trajectory, the estimator on it too.
            let mut z0: Vec<f64> = des.0.iter().chain(des.1.iter()).copied().collect();
            if filter {
                let prev = des.0 - des.1 * cfg.control_dt;
                z0.extend(prev.iter().chain(des.1.iter()));
            }
            let mut worst: f64 = 0.0;
            for j in 0..n {
                let h = 1e-6 * (1.0 + z0[j].abs());
                let (mut zp, mut zm) = (z0.clone(), z0.clone());
                zp[j] += h;
                zm[j] -= h;
                let fp = closed_loop_step(&model, cfg, &mut ctrl, &zp, &des);
                let fm = closed_loop_step(&model, cfg, &mut ctrl, &zm, &des);
                let col: Vec<f64> = (0..n).map(|i| (fp[i] - fm[i]) / (2.0 * h)).collect();
                let scale = col.iter().fold(1.0f64, |m, c| m.max(c.abs()));
                for (i, c) in col.iter().enumerate() {
                    worst = worst.max((phi.get(i, j) - c).abs() / scale);
                }
            }
            eprintln!("{law}, filter {filter}: worst column-relative error {worst:.1e}");
            assert!(
                worst < 1e-8,
                "{law}, filter {filter}: worst column-relative error {worst:e}"
            );
        }
    }
}

#[test]
fn continuous_jacobian_matches_finite_differences_of_the_dynamics() {
    let model = Model::<5>::anat();
    let params = LawParams::defaults(&model).unwrap();
    let des = anat_point();
    let cfg = smooth_cfg(false);
    let plant = model.with_scaled_inertia(&SVector::repeat(0.1)).unwrap();
    for law in Law::ALL {
        let mut ctrl = registry::build(law, &model, &params).unwrap();
        let mut lin = Linearizer::with_plant(plant.clone(), cfg).unwrap();
        lin.linearize(&mut ctrl, &des.0, &des.1, &des.2).unwrap();
        let a = lin.continuous();
        let mut d = Data::new(&plant);
        // ẋ = (v, aba(q, v, law(q, v) − friction(v))), by ABA (not its derivatives).
        let mut f = |x: &[f64]| -> Vec<f64> {
            let q = SVector::<f64, 5>::from_column_slice(&x[..5]);
            let v = SVector::<f64, 5>::from_column_slice(&x[5..]);
            let tau = ctrl.update(&q, &v, &des.0, &des.1, &des.2).unwrap().tau;
            let fr = anat_core::friction::total(&plant, &v, cfg.coulomb_v_eps);
            let acc = *aba(&plant, &mut d, &q, &v, &(tau - fr));
            v.iter().chain(acc.iter()).copied().collect()
        };
        let x0: Vec<f64> = des.0.iter().chain(des.1.iter()).copied().collect();
        for j in 0..10 {
            let h = 1e-6 * (1.0 + x0[j].abs());
            let (mut xp, mut xm) = (x0.clone(), x0.clone());
            xp[j] += h;
            xm[j] -= h;
            let (fp, fm) = (f(&xp), f(&xm));
            let scale = (0..10).fold(1.0f64, |m, i| m.max(((fp[i] - fm[i]) / (2.0 * h)).abs()));
            for i in 0..10 {
                let fd = (fp[i] - fm[i]) / (2.0 * h);
                let e = (a.get(i, j) - fd).abs() / scale;
                assert!(
                    e < 1e-6,
                    "{law}: A[{i},{j}] = {} vs {fd} ({e:e})",
                    a.get(i, j)
                );
            }
        }
    }
}

#[test]
fn law_jacobian_of_pd_gravity_is_the_gravity_derivative_minus_the_gains() {
    // τ = G(q) + Kp (q_d − q) + Kd (q̇_d − q̇): ∂τ/∂q = ∂G/∂q − Kp, ∂τ/∂q̇ = −Kd,
    // ∂G/∂q from the analytical RNEA derivatives at q̇ = q̈ = 0.
    let model = Model::<5>::anat();
    let params = LawParams::defaults(&model).unwrap();
    let des = anat_point();
    let mut ctrl = registry::build(Law::PdGravity, &model, &params).unwrap();
    let mut lin = Linearizer::new(&model, SimConfig::ideal()).unwrap();
    lin.linearize(&mut ctrl, &des.0, &des.1, &des.2).unwrap();
    let (kq, kv) = lin.law_jacobian();
    let (mut d, mut dd) = (Data::new(&model), DerivativesData::new(&model));
    let z = SVector::zeros();
    rnea_derivatives(&model, &mut d, &mut dd, &des.0, &z, &z, Friction::None);
    let want_q = dd.dtau_dq - nalgebra::SMatrix::from_diagonal(&params.gains.kp);
    let want_v = -nalgebra::SMatrix::<f64, 5, 5>::from_diagonal(&params.gains.kd);
    assert!(
        (kq - want_q).norm() < 1e-8 * want_q.norm(),
        "{kq} vs {want_q}"
    );
    assert!(
        (kv - want_v).norm() < 1e-8 * want_v.norm(),
        "{kv} vs {want_v}"
    );
}

#[test]
fn bisection_finds_a_known_limit() {
    for (limit, start) in [(0.0123, 1e-3), (0.0123, 0.1), (3.7, 1.0)] {
        let r = largest_stable(start, 1e-6, 100.0, 1e-4, |x| Ok(x <= limit)).unwrap();
        match r {
            StableLimit::Between { stable, unstable } => {
                assert!(stable <= limit && unstable > limit);
                assert!(unstable / stable - 1.0 <= 1e-4);
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(
        largest_stable(1.0, 0.5, 8.0, 1e-3, |_| Ok(true)).unwrap(),
        StableLimit::AtLeast(8.0)
    );
    assert_eq!(
        largest_stable(1.0, 0.5, 8.0, 1e-3, |_| Ok(false)).unwrap(),
        StableLimit::Below(0.5)
    );
    assert!(largest_stable(1.0, 2.0, 8.0, 1e-3, |_| Ok(true)).is_err());
}

// ------------------------------------------------------------ the prediction

/// Regulation at the rest posture: the linearised loop is time invariant
/// there, so the spectral radius is the whole story.
fn rest() -> (SVector<f64, 5>, SVector<f64, 5>, SVector<f64, 5>) {
    (
        SVector::from(anat_core::plan::ANAT_REST),
        SVector::zeros(),
        SVector::zeros(),
    )
}

/// Largest |q − q_ref| over the last tenth of `steps` periods, between a run
/// started `dq` off and a reference run from the posture itself (so any
/// offset of the equilibrium cancels).
fn deviation_growth(
    model: &Model<5>,
    cfg: SimConfig,
    law: Law,
    params: &LawParams<5>,
    dq: f64,
    steps: usize,
) -> f64 {
    let des = rest();
    let run = |off: f64| -> Vec<SVector<f64, 5>> {
        let mut ctrl = registry::build(law, model, params).unwrap();
        let q0 = des.0 + SVector::from([off, off, -off, off, -off]);
        let mut sim = Simulator::new(model, cfg, q0).unwrap();
        let mut out = Vec::with_capacity(steps);
        for _ in 0..steps {
            let m = sim.measure();
            let tau = ctrl.update(&m.q, &m.v, &des.0, &des.1, &des.2).unwrap().tau;
            if sim.step(&tau).is_err() {
                out.push(SVector::repeat(f64::INFINITY));
                break;
            }
            out.push(*sim.q());
        }
        out
    };
    let (a, b) = (run(dq), run(0.0));
    let tail = steps - steps / 10;
    let end = a
        .iter()
        .zip(&b)
        .skip(tail)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max);
    if a.len() < steps {
        return f64::INFINITY;
    }
    end / dq
}

/// The spectral radius at the rest posture for `cfg`.
fn radius_at_rest(model: &Model<5>, cfg: SimConfig, law: Law, params: &LawParams<5>) -> f64 {
    let des = rest();
    let mut ctrl = registry::build(law, model, params).unwrap();
    let mut lin = Linearizer::new(model, cfg).unwrap();
    lin.linearize(&mut ctrl, &des.0, &des.1, &des.2)
        .unwrap()
        .spectral_radius
}

/// Periods such that the radius says a deviation changes by `factor`.
fn periods_for(rho: f64, factor: f64) -> usize {
    ((factor.ln() / rho.ln().abs()).ceil() as usize).clamp(50, 40_000)
}

/// `cfg` at control period `dt`, with 10 plant steps per period.
fn at_dt(mut cfg: SimConfig, dt: f64) -> SimConfig {
    cfg.control_dt = dt;
    cfg.plant_dt = dt / 10.0;
    cfg
}

#[test]
fn prediction_holds_at_the_stability_limit() {
    if cfg!(debug_assertions) {
        eprintln!(
            "skipped in debug builds: thousands of simulated periods per law (run with --release)"
        );
        return;
    }
    // With and without armature, ideal and filtered sensing: at 0.7× the
    // limit found by bisection a deviation decays, at 1.4× it grows.
    let with = Model::<5>::anat();
    let without = with.with_armature(SVector::zeros()).unwrap();
    for (name, model) in [("with armature", &with), ("without armature", &without)] {
        let params = LawParams::defaults(model).unwrap();
        for filter in [false, true] {
            // The plant without its smooth Coulomb friction: at rest its
            // slope F_c / v_eps (2000 N·s/m on the lift) would add a stiff
            // damper that these rest-posture limits are not about.
            let base = SimConfig {
                velocity_cutoff_hz: filter.then_some(100.0),
                coulomb: false,
                ..SimConfig::ideal()
            };
            for law in Law::ALL {
                let limit = largest_stable(1e-3, 1e-5, 0.5, 1e-3, |dt| {
                    Ok(radius_at_rest(model, at_dt(base, dt), law, &params) < 1.0)
                })
                .unwrap();
                let StableLimit::Between { stable, .. } = limit else {
                    panic!("{name}, {law}, filter {filter}: {limit:?}");
                };
                for (k, decays) in [(0.7, true), (1.4, false)] {
                    let cfg = at_dt(base, stable * k);
                    let rho = radius_at_rest(model, cfg, law, &params);
                    assert_eq!(
                        rho < 1.0,
                        decays,
                        "{name}, {law}: ρ = {rho} at {k}× the limit"
                    );
                    let steps = periods_for(rho, if decays { 1e2 } else { 1e6 });
                    let g = deviation_growth(model, cfg, law, &params, 1e-9, steps);
                    eprintln!(
                        "{name}, {law}, filter {filter}: limit {:.4} ms; at {k}×: ρ = {rho:.4}, {steps} periods, deviation ×{g:.3e}",
                        stable * 1e3
                    );
                    if decays {
                        assert!(g < 0.1, "{name}, {law}: ρ = {rho} but deviation ×{g}");
                    } else {
                        assert!(g > 10.0, "{name}, {law}: ρ = {rho} but deviation ×{g}");
                    }
                }
            }
        }
    }
}

#[test]
fn the_case_found_by_hand_without_armature_at_one_kilohertz() {
    if cfg!(debug_assertions) {
        eprintln!("skipped in debug builds: simulated periods (run with --release)");
        return;
    }
    // The README's armature paragraph: without armature the paper's gains put
    // a pole near −4300 1/s, which a 1 kHz hold cannot stabilise; with it the
    // fastest is −176 1/s and 1 kHz is stable.
    let with = Model::<5>::anat();
    let without = with.with_armature(SVector::zeros()).unwrap();
    // Rigid body, drives and law only, as found by hand: no Coulomb friction
    // in the plant (at rest its smooth sign is a 2000 N·s/m damper on the lift).
    let cfg = SimConfig {
        coulomb: false,
        ..SimConfig::ideal()
    };
    for (model, stable) in [(&with, true), (&without, false)] {
        let params = LawParams::defaults(model).unwrap();
        let des = rest();
        let mut ctrl = registry::build(Law::Hierarchical, model, &params).unwrap();
        let mut lin = Linearizer::new(model, cfg).unwrap();
        let s = lin.linearize(&mut ctrl, &des.0, &des.1, &des.2).unwrap();
        eprintln!(
            "armature {stable}: ρ = {:.4}, fastest pole {:.1} {:+.1}i, slowest {:.3} {:+.3}i",
            s.spectral_radius, s.fastest.0, s.fastest.1, s.slowest.0, s.slowest.1
        );
        assert_eq!(s.spectral_radius < 1.0, stable);
        assert!(s.slowest.0 < 0.0, "continuous loop stable in both cases");
        let steps = periods_for(s.spectral_radius, if stable { 1e3 } else { 1e6 });
        let g = deviation_growth(model, cfg, Law::Hierarchical, &params, 1e-9, steps);
        eprintln!("{steps} periods: deviation ×{g:.3e}");
        if stable {
            assert!(s.fastest.0 > -300.0, "{:?}", s.fastest);
            assert!(g < 0.1, "deviation ×{g}");
        } else {
            assert!(s.fastest.0 < -2000.0, "{:?}", s.fastest);
            assert!(g > 10.0, "deviation ×{g}");
        }
    }
}
