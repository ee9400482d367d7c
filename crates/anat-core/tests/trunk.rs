//! ANAT trunks of k modules: k = 5 is the embedded ANAT, the tip follows eq. (5)
//! generalised to k − 2 arm modules, the scaling keeps reach and mass.
mod common;
use anat_core::control::Gains;
use anat_core::experiment::anat_rest;
use anat_core::robots::{
    anat_trunk_gains, anat_trunk_module_length, anat_trunk_rest, anat_trunk_urdf, ANAT_LENGTHS,
    ANAT_TRUNK_MODULES,
};
use anat_core::{crba, rnea, tip_position, Data, Error, Model, UrdfModel, UrdfOptions, MAX_DOF};
use common::*;
use nalgebra::{SVector, Vector3};
use rand::Rng;

/// Eq. (5) for a trunk: lift q1, arm modules q2 … q(k−1) of length `lm`
/// (3L/(k−2) by the scaling rule, written out here), wrist q_k of length L3,
/// tool pitch `qp`. Planar angles accumulate along the chain.
fn trunk_eq5(q: &[f64], qp: f64) -> Vector3<f64> {
    let k = q.len();
    let (l1, l2, l, l3, l4) = ANAT_LENGTHS;
    let lm = 3.0 * l / (k as f64 - 2.0);
    let (mut x, mut y, mut th) = (l1, 0.0, 0.0);
    for &qj in &q[1..k - 1] {
        th += qj;
        x += lm * th.cos();
        y += lm * th.sin();
    }
    th += q[k - 1];
    let reach = l3 + l4 * qp.sin();
    Vector3::new(
        x + reach * th.cos(),
        y + reach * th.sin(),
        -l4 * qp.cos() + l2 + q[0],
    )
}

fn check_tip<const K: usize>(seed: u64) {
    let mut r = rng(seed);
    for _ in 0..4 {
        let (qp, qr) = (r.random_range(-1.5..1.5), r.random_range(-3.0..3.0));
        let m = Model::<K>::anat_trunk_locked(qp, qr).unwrap();
        let mut d = Data::new(&m);
        for _ in 0..50 {
            let q = SVector::<f64, K>::from_fn(|i, _| {
                if i == 0 {
                    r.random_range(-0.15..0.15)
                } else {
                    r.random_range(-2.6..2.6)
                }
            });
            let p = tip_position(&m, &mut d, &q).unwrap();
            let e = trunk_eq5(q.as_slice(), qp);
            assert!(
                (p - e).norm() < 1e-12,
                "k = {K}: tip {p:?} differs from eq. (5) {e:?}"
            );
        }
    }
}

#[test]
fn trunk_tip_follows_generalised_eq5() {
    check_tip::<3>(1);
    check_tip::<4>(2);
    check_tip::<5>(3);
    check_tip::<10>(4);
    check_tip::<20>(5);
    check_tip::<30>(6);
}

#[test]
fn five_module_trunk_is_the_embedded_anat() {
    let (t, a) = (Model::<5>::anat_trunk().unwrap(), Model::<5>::anat());
    assert_eq!(t.joint_names(), a.joint_names());
    assert_eq!(t.joints(), a.joints());
    assert_eq!(t.parents(), a.parents());
    assert_eq!(t.limits(), a.limits());
    assert_eq!(t.damping(), a.damping());
    assert_eq!(t.coulomb(), a.coulomb());
    assert_eq!(t.armature(), a.armature());
    for i in 0..5 {
        assert!((t.placements()[i].trans - a.placements()[i].trans).norm() < 1e-15);
        assert!((t.placements()[i].rot - a.placements()[i].rot).norm() < 1e-15);
        let (yt, ya) = (&t.inertias()[i], &a.inertias()[i]);
        assert!((yt.mass - ya.mass).abs() < 1e-15, "body {}", i + 1);
        assert!((yt.com - ya.com).norm() < 1e-15, "body {}", i + 1);
        assert!(
            (yt.rot_inertia - ya.rot_inertia).norm() < 1e-15,
            "body {}",
            i + 1
        );
    }
    // And so the dynamics agree.
    let mut r = rng(7);
    let (mut dt, mut da) = (Data::new(&t), Data::new(&a));
    for _ in 0..10 {
        let (q, v, acc) = (randn::<5>(&mut r), randn::<5>(&mut r), randn::<5>(&mut r));
        let tt = *rnea(&t, &mut dt, &q, &v, &acc);
        assert!((tt - rnea(&a, &mut da, &q, &v, &acc)).norm() < 1e-12 * tt.norm());
        let bt = *crba(&t, &mut dt, &q);
        assert!((bt - crba(&a, &mut da, &q)).norm() < 1e-12 * bt.norm());
    }
    assert_eq!(anat_trunk_gains::<5>().unwrap(), Gains::paper());
    assert_eq!(anat_trunk_rest::<5>().unwrap(), anat_rest());
}

#[test]
fn scaling_keeps_reach_mass_and_total_bend() {
    let anat = Model::<5>::anat();
    fn props<const K: usize>() -> (f64, f64, f64, Gains<K>) {
        let m = Model::<K>::anat_trunk().unwrap();
        let mut d = Data::new(&m);
        let reach = tip_position(&m, &mut d, &SVector::zeros()).unwrap().x;
        let rest = anat_trunk_rest::<K>().unwrap();
        let bend: f64 = rest.iter().skip(1).take(K - 2).sum();
        (
            m.total_mass(),
            reach,
            bend,
            anat_trunk_gains::<K>().unwrap(),
        )
    }
    let (l1, _, l, l3, _) = ANAT_LENGTHS;
    let check = |k: usize, (mass, reach, bend): (f64, f64, f64)| {
        assert!(
            (mass - anat.total_mass()).abs() < 1e-9,
            "k = {k}: mass {mass}"
        );
        assert!(
            (reach - (l1 + 3.0 * l + l3)).abs() < 1e-12,
            "k = {k}: reach {reach}"
        );
        // The ANAT's modules bend 1.4 rad in all; the interpolated arc 1.425 for a long trunk.
        assert!((1.2..=1.43).contains(&bend), "k = {k}: total bend {bend}");
        assert!(anat_trunk_module_length(k) * (k as f64 - 2.0) - 3.0 * l < 1e-15);
    };
    let (m3, r3, b3, g3) = props::<3>();
    check(3, (m3, r3, b3));
    assert_eq!((g3.kp[1], g3.kd[1]), (35.0, 1.85));
    let (m10, r10, b10, g10) = props::<10>();
    check(10, (m10, r10, b10));
    // Lift and wrist keep the paper's gains; modules run from joint 2's to joint 4's.
    assert_eq!((g10.kp[0], g10.kp[9], g10.kd[9]), (100.0, 20.0, 4.0));
    assert_eq!((g10.kp[1], g10.kp[8]), (35.0, 25.0));
    let (m30, r30, b30, _) = props::<30>();
    check(30, (m30, r30, b30));
    assert!((b30 - 1.425).abs() < 0.01, "{b30}");
}

#[test]
fn every_module_count_loads_and_bad_counts_are_typed_errors() {
    // The public loader takes any DOF (past MAX_DOF as a `DynModel`).
    for k in ANAT_TRUNK_MODULES {
        let text = anat_trunk_urdf(k).unwrap();
        let u = UrdfModel::from_str_labeled(&text, "trunk", &UrdfOptions::default()).unwrap();
        assert_eq!(u.dof(), k + 2, "k = {k}: all joints active, none locked");
        if k + 2 > MAX_DOF {
            assert_eq!(u.build_dyn().unwrap().dof(), k + 2);
        }
    }
    for k in [0, 2, 31] {
        let err = anat_trunk_urdf(k).unwrap_err();
        assert!(
            matches!(err, Error::OutOfRange { value, .. } if value == k as f64),
            "{err}"
        );
    }
    assert!(matches!(
        Model::<2>::anat_trunk().unwrap_err(),
        Error::OutOfRange { value: 2.0, .. }
    ));
    assert!(anat_trunk_gains::<31>().is_err());
    assert!(anat_trunk_rest::<1>().is_err());
}

/// What a run of the rectangle on a trunk shows about its posture.
#[derive(Debug)]
struct PostureRun {
    /// Workspace RMS error |x − x_d| [m].
    ws_rms: f64,
    /// Largest IK error |FK(q_d) − x_d| [m].
    ik_max: f64,
    /// Largest |q_d,j − rest_j| over the arm modules and the run [rad].
    max_from_rest: f64,
    /// Largest |Σ_modules (q_d,j − rest_j)|: the change of the arc's total bend [rad].
    max_bend_change: f64,
    /// Smallest distance of the lift from its limits [m].
    lift_margin: f64,
    /// Smallest distance of any revolute joint from its limits [rad].
    revolute_margin: f64,
    /// Largest |q_d(t) − q_d(t − lap)| over the last lap [rad or m].
    lap_drift: f64,
}

/// The experiment on the `K`-module trunk with its own gains, rest posture and
/// IK defaults (the plan of `anat --modules K`), ideal plant, hierarchical law.
fn rectangle_posture<const K: usize>(laps: u32) -> PostureRun {
    use anat_core::control::{Controller, Hierarchical};
    use anat_core::{Ik, Plan, PlanSpec, Runner, Shape, SimConfig, Simulator};
    let m = Model::<K>::anat_trunk().unwrap();
    let gains = Gains::default_for(&m).expect("the trunk carries its gains");
    assert_eq!(gains, anat_trunk_gains::<K>().unwrap());
    let mut spec = PlanSpec::new(Shape::Rectangle);
    spec.laps = Some(laps);
    let plan = Plan::new(&m, &spec).unwrap();
    let rest = anat_trunk_rest::<K>().unwrap();
    assert_eq!(plan.q_rest, rest, "the plan's default rest is the trunk's");
    let mut ctl = Hierarchical::new(&m, gains);
    let mut sim = Simulator::new(&m, SimConfig::ideal(), plan.q0).unwrap();
    let mut ik = Ik::new(&m, plan.q0, plan.ik_cfg).unwrap();
    let mut runner = Runner::new(&m, plan.control_dt);
    let per_lap = (plan.lap_time / plan.control_dt).round() as usize;
    let mut q_d_hist: Vec<SVector<f64, K>> = Vec::with_capacity(plan.steps);
    let mut out = PostureRun {
        ws_rms: 0.0,
        ik_max: 0.0,
        max_from_rest: 0.0,
        max_bend_change: 0.0,
        lift_margin: f64::INFINITY,
        revolute_margin: f64::INFINITY,
        lap_drift: 0.0,
    };
    let mut se = 0.0;
    for k in 0..plan.steps {
        let r = runner
            .step(
                k,
                &m,
                &mut ctl as &mut dyn Controller<K>,
                &mut sim,
                &mut ik,
                &plan.traj,
            )
            .unwrap();
        se += (r.x - r.x_d).norm_squared();
        out.ik_max = out.ik_max.max(ik.status().position_error);
        let dev = r.q_d - rest;
        let arm = dev.rows(1, K - 2);
        out.max_from_rest = out.max_from_rest.max(arm.amax());
        out.max_bend_change = out.max_bend_change.max(arm.sum().abs());
        for (j, l) in m.limits().iter().enumerate() {
            let margin = (r.q[j] - l.lower).min(l.upper - r.q[j]);
            let slot = if j == 0 {
                &mut out.lift_margin
            } else {
                &mut out.revolute_margin
            };
            *slot = slot.min(margin);
        }
        if k + per_lap >= plan.steps {
            out.lap_drift = out.lap_drift.max((r.q_d - q_d_hist[k - per_lap]).amax());
        }
        q_d_hist.push(r.q_d);
    }
    out.ws_rms = (se / plan.steps as f64).sqrt();
    eprintln!("k = {K}: {out:?}");
    out
}

#[test]
fn null_space_keeps_long_trunks_near_their_rest_arc() {
    if cfg!(debug_assertions) {
        eprintln!(
            "skipped in debug builds: simulates 3 laps on 30-DOF trunks (run with --release)"
        );
        return;
    }
    // The 5-DOF ANAT (the 5-module trunk) in the same run is the reference.
    let anat = rectangle_posture::<5>(3);
    let check = |k: usize, run: PostureRun| {
        let rho = 3.0 / (k as f64 - 2.0);
        // Tracking: the ideal-plant bound of the ANAT (tests/control.rs).
        assert!(
            run.ws_rms <= 0.05e-3,
            "k = {k}: workspace RMS {} m",
            run.ws_rms
        );
        assert!(run.ik_max <= 1e-6, "k = {k}: IK error {} m", run.ik_max);
        // The posture term spreads the motion over the modules: each moves
        // about ρ times as far from rest as an ANAT module (measured 1.2–1.35×
        // that), and the arc's total bend changes about as much as the
        // ANAT's three modules' (measured 1.35–1.56×).
        assert!(
            run.max_from_rest <= 1.5 * rho * anat.max_from_rest,
            "k = {k}: a module {} rad from rest (ANAT {})",
            run.max_from_rest,
            anat.max_from_rest
        );
        assert!(
            run.max_bend_change <= 2.0 * anat.max_bend_change,
            "k = {k}: total bend changed by {} rad (ANAT {})",
            run.max_bend_change,
            anat.max_bend_change
        );
        // The lift rises 0.08 m · sin 30° = 0.04 m of its ±0.15 m (by hand);
        // no revolute joint comes within 1.5 rad of its ±2.6 rad (measured ≥ 2.09).
        assert!(run.lift_margin >= 0.15 - 0.04 - 1e-4, "k = {k}: {run:?}");
        assert!(run.revolute_margin >= 1.5, "k = {k}: {run:?}");
        // The null space settles in the first lap: laps 2 and 3 are the same.
        assert!(
            run.lap_drift <= 1e-9,
            "k = {k}: lap drift {}",
            run.lap_drift
        );
    };
    check(10, rectangle_posture::<10>(3));
    check(20, rectangle_posture::<20>(3));
    check(30, rectangle_posture::<30>(3));
}
