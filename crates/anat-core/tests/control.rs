//! The hierarchical law and the tracking chain: eq. (24) recomputed
//! independently, the paper's stability claims, IK accuracy and repeatability.
mod common;
use anat_core::control::{
    ComputedTorque, Controller, Evaluation, Gains, Hierarchical, PdGravity, Robust, SlotineLi,
};
use anat_core::experiment::{anat_rectangle, anat_rest, validate_plan, Runner};
use anat_core::ik::{damped_pseudo_inverse, pseudo_inverse, velocity_ik, Ik, IkConfig};
use anat_core::sim::{SimConfig, Simulator};
use anat_core::trajectory::Trajectory;
use anat_core::{coriolis_matrix, crba, gravity_torque, Data, Model};
use common::*;
use nalgebra::{SMatrix, SVector};

/// Eq. (24) by the book: for each i build q̄_i, q̄̇_i, v*_i, a*_i and take row i
/// of B a* + C v* + G from the explicit matrices.
fn eq24_reference<const N: usize>(
    model: &Model<N>,
    gains: &Gains<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    q_d: &SVector<f64, N>,
    v_d: &SVector<f64, N>,
    a_d: &SVector<f64, N>,
) -> SVector<f64, N> {
    let mut d = Data::new(model);
    let mut tau = SVector::zeros();
    for i in 0..N {
        let g = gains.kp[i] / gains.kd[i];
        let e = q_d[i] - q[i];
        let ed = v_d[i] - v[i];
        let s = ed + g * e;
        let mut qb = *q_d;
        qb[i] = q[i];
        let mut vb = *v_d;
        vb[i] = v[i];
        let mut vs = *v_d;
        vs[i] = v_d[i] + g * e;
        let mut as_ = *a_d;
        as_[i] = a_d[i] + g * ed;
        let b: SMatrix<f64, N, N> = *crba(model, &mut d, &qb);
        let c: SMatrix<f64, N, N> = *coriolis_matrix(model, &mut d, &qb, &vb);
        let gg = *gravity_torque(model, &mut d, &qb);
        let row = b * as_ + c * vs + gg;
        // The model's friction: viscous on the measured velocity, Coulomb as
        // tanh(q̇_d / 1 mm/s) on the desired one.
        let friction = model.damping()[i] * v[i] + model.coulomb()[i] * (v_d[i] / 1e-3).tanh();
        tau[i] = row[i] + friction + gains.kd[i] * s;
    }
    tau
}

fn check_eq24<const N: usize>(model: &Model<N>, seed: u64) {
    let mut r = rng(seed);
    let gains = Gains::new(
        SVector::from_fn(|i, _| 10.0 + i as f64),
        SVector::from_fn(|i, _| 1.0 + 0.5 * i as f64),
    )
    .unwrap();
    let mut ctl = Hierarchical::new(model, gains);
    for k in 0..100 {
        let (q, v, qd, mut vd, ad) = (
            randn::<N>(&mut r),
            randn::<N>(&mut r),
            randn::<N>(&mut r),
            randn::<N>(&mut r),
            randn::<N>(&mut r),
        );
        if k % 2 == 1 {
            // Desired velocities inside the Coulomb term's smooth transition.
            vd *= 1e-3;
        }
        let out = ctl.update(&q, &v, &qd, &vd, &ad).unwrap();
        let reference = eq24_reference(model, &gains, &q, &v, &qd, &vd, &ad);
        let err = (out.tau - reference).norm() / reference.norm().max(1.0);
        assert!(
            err < 1e-10,
            "hierarchical torque differs from eq. (24): {err:e}"
        );
        assert!((out.equivalent + out.switching - out.tau).norm() < 1e-12);
    }
}

#[test]
fn hierarchical_torque_equals_eq24_from_explicit_b_c_g() {
    check_eq24(&Model::<5>::anat(), 1);
    check_eq24(&random_model::<7>(2, true), 3);
    check_eq24(&random_model::<8>(4, false), 5); // a tree: subtrees, not suffixes
}

/// The O(N) evaluation against the shared-prefix one (each joint's subtree
/// re-run by modified Newton-Euler), with and without the robust term.
fn check_linear_equals_shared_prefix<const N: usize>(model: &Model<N>, seed: u64) {
    let mut r = rng(seed);
    let gains = Gains::new(
        SVector::from_fn(|i, _| 5.0 + 3.0 * i as f64),
        SVector::from_fn(|i, _| 0.5 + 0.25 * i as f64),
    )
    .unwrap();
    let robust = Robust {
        k: SVector::from_fn(|i, _| 0.1 * (i + 1) as f64),
        phi: SVector::repeat(0.05),
    };
    for with_robust in [false, true] {
        let make = |e: Evaluation| {
            let h = Hierarchical::new(model, gains).with_evaluation(e);
            if with_robust {
                h.with_robust(robust).unwrap()
            } else {
                h
            }
        };
        let mut fast = make(Evaluation::Linear);
        let mut reference = make(Evaluation::SharedPrefix);
        assert_eq!(fast.evaluation(), Evaluation::Linear);
        for k in 0..20 {
            // Half the states far from the desired one, half close to it.
            let spread = if k % 2 == 0 { 1.0 } else { 1e-3 };
            let qd = randn::<N>(&mut r);
            let vd = randn::<N>(&mut r);
            let q = qd + randn::<N>(&mut r) * spread;
            let v = vd + randn::<N>(&mut r) * spread;
            let ad = randn::<N>(&mut r);
            let a = fast.update(&q, &v, &qd, &vd, &ad).unwrap();
            let b = reference.update(&q, &v, &qd, &vd, &ad).unwrap();
            let err = (a.tau - b.tau).norm() / b.tau.norm();
            assert!(
                err < 1e-12,
                "N = {N}, robust {with_robust}: O(N) and shared-prefix differ by {err:e}"
            );
            let err = (a.equivalent - b.equivalent).norm() / b.equivalent.norm();
            assert!(err < 1e-12, "N = {N}: equivalent parts differ by {err:e}");
            assert_eq!(a.switching, b.switching);
        }
    }
}

#[test]
fn linear_evaluation_equals_shared_prefix_on_anat_chains_and_trees() {
    check_linear_equals_shared_prefix(&Model::<5>::anat(), 11);
    check_linear_equals_shared_prefix(&random_model::<1>(12, true), 13);
    check_linear_equals_shared_prefix(&random_model::<3>(14, true), 15);
    check_linear_equals_shared_prefix(&random_model::<7>(16, true), 17);
    check_linear_equals_shared_prefix(&random_model::<12>(18, true), 19);
    check_linear_equals_shared_prefix(&random_model::<30>(20, true), 21);
    check_linear_equals_shared_prefix(&random_model::<8>(22, false), 23);
    check_linear_equals_shared_prefix(&random_model::<16>(24, false), 25);
    check_linear_equals_shared_prefix(&random_model::<30>(26, false), 27);
    check_linear_equals_shared_prefix(&random_model_with::<30>(28, false, true), 29);
}

/// [`random_model`] with every placement unrotated (URDF `rpy="0 0 0"`), as
/// in the ANAT: the O(N) evaluation then turns its laws about the joint axis
/// alone (revolute x, y, z) or not at all (prismatic).
fn unrotated_model<const N: usize>(seed: u64, chain: bool) -> Model<N> {
    let (mut bodies, tip) = random_bodies(N, seed, chain, false);
    for b in &mut bodies {
        b.placement.rot = nalgebra::Matrix3::identity();
    }
    Model::from_bodies("unrotated", &bodies, tip, [0.0, 0.0, -9.81]).unwrap()
}

#[test]
fn linear_evaluation_equals_shared_prefix_with_unrotated_placements() {
    check_linear_equals_shared_prefix(&unrotated_model::<2>(30, true), 31);
    check_linear_equals_shared_prefix(&unrotated_model::<7>(32, true), 33);
    check_linear_equals_shared_prefix(&unrotated_model::<30>(34, true), 35);
    check_linear_equals_shared_prefix(&unrotated_model::<12>(36, false), 37);
    check_linear_equals_shared_prefix(&unrotated_model::<30>(38, false), 39);
}

#[test]
fn controllers_reject_non_finite_inputs_and_bad_gains() {
    let m = Model::<5>::anat();
    let mut ctl = Hierarchical::new(&m, Gains::paper());
    let z = SVector::<f64, 5>::zeros();
    let mut bad = z;
    bad[3] = f64::NAN;
    let err = ctl.update(&z, &z, &bad, &z, &z).unwrap_err();
    assert!(
        matches!(
            err,
            anat_core::Error::NonFinite {
                what: "q_d",
                index: 3,
                ..
            }
        ),
        "{err}"
    );
    let err = Gains::<5>::new(
        SVector::repeat(1.0),
        SVector::from([1.0, 0.0, 1.0, 1.0, 1.0]),
    )
    .unwrap_err();
    assert!(err.to_string().contains("kd"), "{err}");
    assert!(Gains::<5>::from_slices(&[1.0; 4], &[1.0; 5]).is_err());
    let r = Robust {
        k: SVector::repeat(1.0),
        phi: SVector::repeat(0.0),
    };
    assert!(Hierarchical::new(&m, Gains::paper())
        .with_robust(r)
        .is_err());
}

#[test]
fn paper_pseudo_inverse_maps_workspace_velocity() {
    let m = Model::<5>::anat();
    let mut d = Data::new(&m);
    let q = anat_rest();
    let xd = nalgebra::Vector3::new(0.01, -0.02, 0.03);
    let qd = velocity_ik(&m, &mut d, &q, &xd).unwrap();
    let j = anat_core::position_jacobian(&m, &mut d, &q).unwrap();
    assert!((j * qd - xd).norm() < 1e-12);
    // Minimum norm: qd lies in the row space of J (orthogonal to the null space).
    let jp = pseudo_inverse(&j).unwrap();
    let null = SMatrix::<f64, 5, 5>::identity() - jp * j;
    assert!((null * qd).norm() < 1e-12);
}

/// The ANAT's planar joints 2–5 stretched straight (q2 … q5 = 0) with the tool
/// pointing down: every revolute joint moves the tool only along y, so J loses
/// the x direction (rank 2). Expected values by hand from eq. (5) with the
/// documented lengths L1 = 0.10, L = 0.20, L3 = 0.12 m (docs/design.md).
#[test]
fn pseudo_inverse_at_the_stretched_anat_singularity() {
    let m = Model::<5>::anat();
    let mut d = Data::new(&m);
    let q = SVector::<f64, 5>::from([0.05, 0.0, 0.0, 0.0, 0.0]);
    let j = anat_core::position_jacobian(&m, &mut d, &q).unwrap();
    // ∂(x, y, z)/∂q at q2..q5 = 0, q6 = 0: ∂x/∂q = 0 (all sines vanish), ∂y/∂q_k
    // is the reach beyond joint k, ∂z/∂q1 = 1.
    let (l, l3) = (0.20, 0.12);
    let row_y = [0.0, 3.0 * l + l3, 2.0 * l + l3, l + l3, l3];
    let j_hand = SMatrix::<f64, 3, 5>::from_fn(|r, c| match (r, c) {
        (1, c) => row_y[c],
        (2, 0) => 1.0,
        _ => 0.0,
    });
    assert!((j - j_hand).norm() < 1e-12, "J = {j}, by hand {j_hand}");
    // Singular values, independently: the rows are orthogonal, so σ = |row z| = 1,
    // |row y| = √0.9056 and 0; nalgebra's SVD of J agrees.
    let ny2: f64 = row_y.iter().map(|v| v * v).sum();
    assert!((ny2 - 0.9056).abs() < 1e-12);
    let mut sv: Vec<f64> = j
        .svd(false, false)
        .singular_values
        .iter()
        .copied()
        .collect();
    sv.sort_by(f64::total_cmp);
    assert!(sv[0] < 1e-12, "σ_min {} (J still has rank 3)", sv[0]);
    assert!(
        (sv[1] - ny2.sqrt()).abs() < 1e-12 && (sv[2] - 1.0).abs() < 1e-12,
        "{sv:?}"
    );

    // Eq. (4) has no answer there: a typed error with the evidence, not infinities.
    match pseudo_inverse(&j) {
        Err(anat_core::Error::Singular { what, value }) => {
            assert_eq!(what, "J Jᵀ (eq. 4)");
            assert!(value < 1e-6, "reported σ_min {value}");
        }
        other => panic!("expected Error::Singular, got {other:?}"),
    }

    // The damped inverse takes full damping λ = λ_max at σ = 0 and is then
    // Jᵀ diag(1/λ², 1/(0.9056 + λ²), 1/(1 + λ²)) since J Jᵀ = diag(0, 0.9056, 1).
    let lambda_max = 0.05;
    let (jp, sigma, lambda) = damped_pseudo_inverse(&j, 0.02, lambda_max).unwrap();
    assert!(sigma < 1e-6, "σ {sigma}");
    assert!((lambda - lambda_max).abs() < 1e-9, "λ {lambda}");
    let l2 = lambda_max * lambda_max;
    let inv = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(
        1.0 / l2,
        1.0 / (ny2 + l2),
        1.0 / (1.0 + l2),
    ));
    let jp_hand = j_hand.transpose() * inv;
    assert!((jp - jp_hand).norm() < 1e-9, "J⁺ = {jp}, by hand {jp_hand}");
    // Asked to move along the lost x direction, the joints do not move at all;
    // along y the tool gets the fraction 0.9056 / (0.9056 + λ²) of the request.
    let x = nalgebra::Vector3::new(1.0, 0.0, 0.0);
    assert!((jp * x).norm() < 1e-12, "q̇ for ẋ along x: {}", jp * x);
    let y = nalgebra::Vector3::new(0.0, 1.0, 0.0);
    let got = (j * (jp * y))[1];
    assert!((got - ny2 / (ny2 + l2)).abs() < 1e-12, "{got}");
}

fn ideal_run<C: Controller<5>>(ctl: &mut C, laps: u32) -> anat_core::Metrics<5> {
    let m = Model::<5>::anat();
    let traj = anat_rectangle(&m, laps).unwrap();
    let mut ik = Ik::new(&m, anat_rest(), IkConfig::new(anat_rest())).unwrap();
    let mut sim = Simulator::new(&m, SimConfig::ideal(), anat_rest()).unwrap();
    Runner::new(&m, 1e-3)
        .run(&m, ctl, &mut sim, &mut ik, &traj, |_| true)
        .unwrap()
}

#[test]
fn ideal_plant_tracks_within_five_hundredths_of_a_millimetre() {
    let m = Model::<5>::anat();
    let met = ideal_run(&mut Hierarchical::new(&m, Gains::paper()), 2);
    assert!(
        met.ws_rms <= 0.05e-3,
        "workspace RMS {} mm",
        met.ws_rms * 1e3
    );
    assert!(met.ik_max_error <= 1e-6, "IK error {} m", met.ik_max_error);
    // The baselines run the same loop (and the model-based ones track as well).
    let sl = ideal_run(&mut SlotineLi::new(&m, Gains::paper()), 1);
    let ct = ideal_run(&mut ComputedTorque::critically_damped(&m, 20.0).unwrap(), 1);
    let pd = ideal_run(&mut PdGravity::new(&m, Gains::paper()), 1);
    assert!(
        sl.ws_rms <= 0.05e-3 && ct.ws_rms <= 0.05e-3,
        "SL {} CT {}",
        sl.ws_rms,
        ct.ws_rms
    );
    assert!(
        pd.ws_rms > met.ws_rms,
        "PD+G should track worse than the model-based law"
    );
}

/// The paper's assumption: joint i off, the others on their trajectories. Its
/// Lyapunov function V_i = ½ B_ii(q̄_i) S_i² must decay.
#[test]
fn single_joint_offset_lyapunov_function_decays() {
    let m = Model::<5>::anat();
    let traj = anat_rectangle(&m, 1).unwrap();
    for i in 0..5 {
        let mut ik = Ik::new(&m, anat_rest(), IkConfig::new(anat_rest())).unwrap();
        let mut q0 = anat_rest();
        q0[i] += if i == 0 { 0.01 } else { 5f64.to_radians() };
        let mut sim = Simulator::new(&m, SimConfig::ideal(), q0).unwrap();
        let mut ctl = Hierarchical::new(&m, Gains::paper());
        let gamma = Gains::paper().gamma()[i];
        let mut d = Data::new(&m);
        let mut v0 = None;
        let mut vmax: f64 = 0.0;
        let mut vlast = 0.0;
        Runner::new(&m, 1e-3)
            .run(&m, &mut ctl, &mut sim, &mut ik, &traj, |r| {
                let mut qb = r.q_d;
                qb[i] = r.q[i];
                let bii = crba(&m, &mut d, &qb)[(i, i)];
                let s = (r.v_d[i] - r.v[i]) + gamma * (r.q_d[i] - r.q[i]);
                let vi = 0.5 * bii * s * s;
                v0.get_or_insert(vi);
                vmax = vmax.max(vi);
                vlast = vi;
                r.t < 3.0
            })
            .unwrap();
        let v0 = v0.unwrap();
        let rise = vmax / v0 - 1.0;
        eprintln!(
            "joint {}: V(0) = {v0:.3e}, V(3 s) = {vlast:.3e}, largest rise {:.2} %",
            i + 1,
            rise * 100.0
        );
        assert!(
            vlast < 1e-3 * v0,
            "joint {}: V_i did not decay ({v0:e} -> {vlast:e})",
            i + 1
        );
        assert!(
            rise < 0.05,
            "joint {}: V_i rose by {:.1} %",
            i + 1,
            rise * 100.0
        );
    }
}

/// With every joint off at once the paper's claim holds for its friction
/// model, eq. (1): viscous only. With the ANAT's Coulomb friction the start is
/// at rest with q̇_d = 0, where the compensation on q̇_d is zero and the plant's
/// friction holds the joints (measured: max |S_i| after 2 s = 8.6e-3).
#[test]
fn all_joints_off_sliding_variables_converge_within_two_seconds() {
    let anat = Model::<5>::anat();
    let m = anat
        .with_friction(*anat.damping(), SVector::zeros())
        .unwrap();
    let traj = anat_rectangle(&m, 1).unwrap();
    let mut ik = Ik::new(&m, anat_rest(), IkConfig::new(anat_rest())).unwrap();
    let q0 = anat_rest() + SVector::from([0.01, 0.087, -0.087, 0.087, -0.087]);
    let mut sim = Simulator::new(&m, SimConfig::ideal(), q0).unwrap();
    let mut ctl = Hierarchical::new(&m, Gains::paper());
    let mut worst_after_2s: f64 = 0.0;
    Runner::new(&m, 1e-3)
        .run(&m, &mut ctl, &mut sim, &mut ik, &traj, |r| {
            if r.t >= 2.0 {
                worst_after_2s = worst_after_2s.max(r.sliding.abs().max());
            }
            r.t < 4.0
        })
        .unwrap();
    assert!(
        worst_after_2s < 1e-3,
        "max |S_i| after 2 s = {worst_after_2s:e}"
    );
}

#[test]
fn closed_loop_ik_follows_the_rectangle_and_repeats_laps() {
    let m = Model::<5>::anat();
    let traj = anat_rectangle(&m, 10).unwrap();
    let mut ik = Ik::new(&m, anat_rest(), IkConfig::new(anat_rest())).unwrap();
    let dt = 1e-3;
    let lap = traj.duration() / 10.0;
    let steps_per_lap = (lap / dt).round() as usize;
    let mut worst: f64 = 0.0;
    let mut end_of_lap = Vec::new();
    let n = (traj.duration() / dt).round() as usize + 1;
    for k in 0..n {
        let js = ik.step(&m, &traj.sample(k as f64 * dt), dt).unwrap();
        worst = worst.max(ik.status().position_error);
        if k > 0 && k % steps_per_lap == 0 {
            end_of_lap.push(js.q);
        }
    }
    assert!(worst <= 1e-6, "|FK(q_d) - x_d| reached {worst:e} m");
    let drift = (end_of_lap[9] - end_of_lap[0]).abs().max();
    assert!(
        drift <= 1e-3,
        "lap 10 vs lap 1 joint configuration differs by {drift:e} rad"
    );
    // Without the posture term the same IK does drift in the null space less
    // predictably; with it, the joints return to the rest posture.
    assert!((end_of_lap[0] - anat_rest()).abs().max() < 1e-2);
}

#[test]
fn unreachable_and_too_fast_trajectories_are_rejected_before_running() {
    let m = Model::<5>::anat();
    let far = anat_core::Polyline::line(
        anat_core::tip_position(&m, &mut Data::new(&m), &anat_rest()).unwrap(),
        nalgebra::Vector3::new(1.5, 0.0, 0.2),
        2.0,
        1,
    )
    .unwrap();
    let err = validate_plan(&m, &far, IkConfig::new(anat_rest()), anat_rest(), 1e-3).unwrap_err();
    assert!(
        matches!(
            err,
            anat_core::Error::Unreachable { .. } | anat_core::Error::LimitViolated { .. }
        ),
        "{err}"
    );
    let fast = {
        let slow = anat_rectangle(&m, 1).unwrap();
        let p = slow.points().to_vec();
        anat_core::Polyline::new(&p, &[0.05; 4], 1).unwrap()
    };
    let err = validate_plan(&m, &fast, IkConfig::new(anat_rest()), anat_rest(), 1e-3).unwrap_err();
    assert!(
        matches!(
            err,
            anat_core::Error::LimitViolated { .. } | anat_core::Error::Unreachable { .. }
        ),
        "{err}"
    );
    let ok = validate_plan(
        &m,
        &anat_rectangle(&m, 2).unwrap(),
        IkConfig::new(anat_rest()),
        anat_rest(),
        1e-3,
    )
    .unwrap();
    assert!(ok.torque_ratio < 1.0 && ok.velocity_ratio < 1.0);
}

#[test]
fn simulator_rejects_bad_configs() {
    let m = Model::<5>::anat();
    let mut cfg = SimConfig::ideal();
    cfg.plant_dt = 1e-300;
    let err = Simulator::new(&m, cfg, anat_rest()).unwrap_err();
    assert!(err.to_string().contains("control_dt / plant_dt"), "{err}");
    cfg.plant_dt = 3e-4; // 1 ms is not a whole number of 0.3 ms steps
    assert!(Simulator::new(&m, cfg, anat_rest()).is_err());
    let mut cfg = SimConfig::ideal();
    cfg.mismatch = -1.5;
    assert!(Simulator::new(&m, cfg, anat_rest()).is_err());
    let mut sim = Simulator::new(&m, SimConfig::ideal(), anat_rest()).unwrap();
    let mut tau = SVector::<f64, 5>::zeros();
    tau[2] = f64::INFINITY;
    assert!(matches!(
        sim.step(&tau),
        Err(anat_core::Error::NonFinite {
            what: "tau",
            index: 2,
            ..
        })
    ));
}
