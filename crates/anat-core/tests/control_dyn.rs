//! One code path for every joint count: each law and the simulator on a `Dyn`
//! model give what they give on the same `Const` model (the independent
//! reference here is the `Const` instance, which the other control tests check
//! against Pinocchio and the shared-prefix evaluation).
mod common;
use anat_core::control::registry::build;
use anat_core::control::{
    ControlLaw, ControlOutputOf, Controller, Evaluation, GainsOf, HierarchicalOf, Law, LawParams,
    LawParamsOf,
};
use anat_core::dof::VecD;
use anat_core::sim::{MeasurementOf, SimulatorOf};
use anat_core::{DynModel, Error, Model, SimConfig, Simulator, UrdfModel};
use common::*;
use nalgebra::{DVector, Dyn, SVector};

fn to_dyn<const N: usize>(x: &SVector<f64, N>) -> DVector<f64> {
    DVector::from_column_slice(x.as_slice())
}

/// Largest `|a − b| / max(1, |b|)` over the entries.
fn rel_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / y.abs().max(1.0))
        .fold(0.0, f64::max)
}

fn dyn_params<const N: usize>(p: &LawParams<N>) -> LawParamsOf<Dyn> {
    let g = |x: &GainsOf<nalgebra::Const<N>>| GainsOf {
        kp: to_dyn(&x.kp),
        kd: to_dyn(&x.kd),
    };
    LawParamsOf {
        gains: g(&p.gains),
        robust: anat_core::control::RobustOf {
            k: to_dyn(&p.robust.k),
            phi: to_dyn(&p.robust.phi),
        },
        computed_torque: g(&p.computed_torque),
    }
}

/// Every law: the same torques term by term at random states, then the same
/// closed-loop trajectory over 200 control periods of a sinusoidal reference.
fn check<const N: usize>(robot: &str, ms: &Model<N>, md: &DynModel, p: &LawParams<N>) {
    assert_eq!(md.dof(), N);
    let pd = dyn_params(p);
    let mut r = rng(11);
    for law in Law::ALL {
        let mut cs = build(law, ms, p).unwrap();
        let mut cd = build(law, md, &pd).unwrap();
        let mut out = ControlOutputOf::zeros(Dyn(N));
        for _ in 0..5 {
            let (q, v) = (randn::<N>(&mut r), randn::<N>(&mut r));
            let (qd, vd, ad) = (
                q + randn::<N>(&mut r) * 0.1,
                randn::<N>(&mut r),
                randn(&mut r),
            );
            let os = cs.update(&q, &v, &qd, &vd, &ad).unwrap();
            cd.update_into(
                &to_dyn(&q),
                &to_dyn(&v),
                &to_dyn(&qd),
                &to_dyn(&vd),
                &to_dyn(&ad),
                &mut out,
            )
            .unwrap();
            for (what, a, b) in [
                ("tau", &out.tau, &os.tau),
                ("equivalent", &out.equivalent, &os.equivalent),
                ("switching", &out.switching, &os.switching),
                ("sliding", &out.sliding, &os.sliding),
            ] {
                let e = rel_diff(a.as_slice(), b.as_slice());
                assert!(e <= 1e-12, "{robot} {law}: {what} differs by {e:e}");
            }
        }
        // Closed loop: the same plant, sensing and noise on both paths.
        let q0 = SVector::<f64, N>::from_fn(|i, _| 0.1 * (i as f64 + 1.0).sin());
        let cfg = SimConfig::realistic();
        let mut ss = Simulator::new(ms, cfg, q0).unwrap();
        let mut sd = SimulatorOf::new(md, cfg, to_dyn(&q0)).unwrap();
        let mut meas = MeasurementOf::zeros(Dyn(N));
        let (mut qd, mut vd, mut ad) = (md.zero_vector(), md.zero_vector(), md.zero_vector());
        for k in 0..200 {
            let t = k as f64 * cfg.control_dt;
            let (s, c) = ((3.0 * t).sin(), (3.0 * t).cos());
            let q_d = q0 + SVector::repeat(0.2 * s);
            let v_d = SVector::<f64, N>::repeat(0.6 * c);
            let a_d = SVector::<f64, N>::repeat(-1.8 * s);
            let m = ss.measure();
            let tau = match cs.update(&m.q, &m.v, &q_d, &v_d, &a_d) {
                Ok(o) => o.tau,
                Err(e) => panic!("{robot} {law}: {e}"),
            };
            ss.step(&tau).unwrap();
            qd.copy_from(&to_dyn(&q_d));
            vd.copy_from(&to_dyn(&v_d));
            ad.copy_from(&to_dyn(&a_d));
            sd.measure_into(&mut meas);
            assert_eq!(meas.q.as_slice(), m.q.as_slice(), "{robot} {law}: q at {k}");
            cd.update_into(&meas.q, &meas.v, &qd, &vd, &ad, &mut out)
                .unwrap();
            sd.step(&out.tau).unwrap();
        }
        let e = rel_diff(sd.q().as_slice(), ss.q().as_slice())
            .max(rel_diff(sd.v().as_slice(), ss.v().as_slice()));
        assert!(e <= 1e-12, "{robot} {law}: trajectory differs by {e:e}");
        assert!(ss.q().iter().all(|x| x.is_finite()));
    }
}

fn uniform<const N: usize>(m: &Model<N>) -> LawParams<N> {
    LawParams::new(
        m,
        GainsOf::uniform(nalgebra::Const::<N>, 20.0, 4.0).unwrap(),
    )
    .unwrap()
}

#[test]
fn anat_dyn_equals_const() {
    let ms = Model::<5>::anat();
    let urdf = UrdfModel::from_str_labeled(
        anat_core::robots::ANAT_URDF,
        "anat",
        &anat_core::robots::anat_options(0.0, 0.0),
    )
    .unwrap();
    let md = urdf.build_dyn().unwrap();
    check("anat", &ms, &md, &LawParams::defaults(&ms).unwrap());
}

#[test]
fn random_chain_and_tree_dyn_equal_const() {
    let (cs, cd) = (random_model::<12>(5, true), random_dyn_model(12, 5, true));
    check("random 12-DOF chain", &cs, &cd, &uniform(&cs));
    let (ts, td) = (random_model::<9>(8, false), random_dyn_model(9, 8, false));
    check("random 9-DOF tree", &ts, &td, &uniform(&ts));
}

/// Both evaluations of eq. (24) agree on a model past any compile-time list.
#[test]
fn dyn_hierarchical_30_dof_evaluations_agree() {
    let m = random_dyn_model(30, 9, false);
    let g = GainsOf::uniform(m.dim(), 20.0, 4.0).unwrap();
    let mut fast = HierarchicalOf::new(&m, g.clone());
    let mut slow = HierarchicalOf::new(&m, g).with_evaluation(Evaluation::SharedPrefix);
    let mut r = rng(3);
    let (mut o1, mut o2) = (
        ControlOutputOf::zeros(m.dim()),
        ControlOutputOf::zeros(m.dim()),
    );
    for _ in 0..4 {
        let x: Vec<VecD<Dyn>> = (0..5).map(|_| randn_dyn(&mut r, 30)).collect();
        fast.update_into(&x[0], &x[1], &x[2], &x[3], &x[4], &mut o1)
            .unwrap();
        slow.update_into(&x[0], &x[1], &x[2], &x[3], &x[4], &mut o2)
            .unwrap();
        let e = rel_diff(o1.tau.as_slice(), o2.tau.as_slice());
        assert!(e <= 1e-12, "30-DOF tree: evaluations differ by {e:e}");
    }
}

/// Vectors of the wrong length are a typed error naming them, not a panic.
#[test]
fn dyn_laws_refuse_wrong_lengths() {
    let m = random_dyn_model(7, 2, true);
    let p = LawParamsOf::new(&m, GainsOf::uniform(m.dim(), 20.0, 4.0).unwrap()).unwrap();
    let (ok, short) = (m.zero_vector(), DVector::zeros(6));
    for law in Law::ALL {
        let mut c = build(law, &m, &p).unwrap();
        let mut out = ControlOutputOf::zeros(m.dim());
        match c.update_into(&ok, &short, &ok, &ok, &ok, &mut out) {
            Err(Error::DimensionMismatch {
                what: "v",
                expected: 7,
                got: 6,
            }) => {}
            other => panic!("{law}: {other:?}"),
        }
        let mut small = ControlOutputOf::zeros(Dyn(6));
        assert!(matches!(
            c.update_into(&ok, &ok, &ok, &ok, &ok, &mut small),
            Err(Error::DimensionMismatch {
                expected: 7,
                got: 6,
                ..
            })
        ));
    }
    let g6 = GainsOf::uniform(Dyn(6), 20.0, 4.0).unwrap();
    assert!(matches!(
        build(
            Law::Hierarchical,
            &m,
            &LawParamsOf {
                gains: g6,
                ..p.clone()
            }
        ),
        Err(Error::DimensionMismatch {
            what: "kp",
            expected: 7,
            got: 6
        })
    ));
    let mut sim = SimulatorOf::new(&m, SimConfig::ideal(), m.zero_vector()).unwrap();
    assert!(matches!(
        sim.step(&short),
        Err(Error::DimensionMismatch {
            what: "tau",
            expected: 7,
            got: 6
        })
    ));
    assert!(matches!(
        SimulatorOf::new(&m, SimConfig::ideal(), short.clone()),
        Err(Error::DimensionMismatch {
            what: "q0",
            expected: 7,
            got: 6
        })
    ));
}
