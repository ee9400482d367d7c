//! Excitation trajectories: rest at both ends, inside the limits, optimised.
use anat_core::{friction, rnea, Data, Model};
use anat_ident::{optimise_excitation, BaseConfig, BaseParams, ExcitationConfig, IdentError};

fn quick_cfg() -> ExcitationConfig {
    let mut c = ExcitationConfig::new(5);
    c.period = 6.0;
    c.starts = 3;
    c.iterations = 15;
    c.samples = 60;
    c
}

#[test]
fn excitation_starts_and_ends_at_rest_within_every_limit() {
    let model = Model::<5>::anat();
    let base = BaseParams::find(
        &model,
        &BaseConfig {
            states: 60,
            ..BaseConfig::default()
        },
    )
    .unwrap();
    let cfg = quick_cfg();
    let exc = optimise_excitation(&model, &base, &cfg).unwrap();
    let f = &exc.trajectory;
    assert_eq!(f.harmonics(), cfg.harmonics);
    for j in 0..5 {
        let [q0, v0, a0] = f.joint(j, 0.0);
        let [q1, v1, a1] = f.joint(j, cfg.period);
        assert!(
            v0.abs() < 1e-12 && a0.abs() < 1e-12,
            "joint {}: not at rest at t = 0",
            j + 1
        );
        assert!(
            v1.abs() < 1e-12 && a1.abs() < 1e-12,
            "joint {}: not at rest at t = T",
            j + 1
        );
        assert!((q1 - q0).abs() < 1e-12);
    }
    // Dense check (10× the optimiser's samples) against the full limits.
    let mut d = Data::new(&model);
    for k in 0..=600 {
        let t = cfg.period * k as f64 / 600.0;
        let [q, v, a] = f.sample::<5>(t);
        let tau = *rnea(&model, &mut d, &q, &v, &a) + friction::total(&model, &v, cfg.v_eps);
        for j in 0..5 {
            let l = &model.limits()[j];
            assert!(
                q[j] >= l.lower && q[j] <= l.upper,
                "joint {} position {}",
                j + 1,
                q[j]
            );
            assert!(
                v[j].abs() <= l.velocity,
                "joint {} velocity {}",
                j + 1,
                v[j]
            );
            assert!(
                a[j].abs() <= cfg.accel_limit[j],
                "joint {} acceleration {}",
                j + 1,
                a[j]
            );
            assert!(
                tau[j].abs() <= l.effort,
                "joint {} torque {}",
                j + 1,
                tau[j]
            );
        }
    }
    assert!(
        exc.peak_ratio.iter().all(|r| *r <= cfg.margin + 1e-12),
        "{:?}",
        exc.peak_ratio
    );
    // The local search only ever keeps improvements over the best start.
    let unrefined = optimise_excitation(
        &model,
        &base,
        &ExcitationConfig {
            iterations: 0,
            ..cfg
        },
    )
    .unwrap();
    assert!(exc.condition <= unrefined.condition);
    assert!(exc.condition.is_finite() && exc.condition > 1.0);
}

#[test]
fn impossible_limits_and_bad_settings_are_errors() {
    let model = Model::<5>::anat();
    let base = BaseParams::find(
        &model,
        &BaseConfig {
            states: 60,
            ..BaseConfig::default()
        },
    )
    .unwrap();
    let cfg = ExcitationConfig {
        harmonics: 1,
        ..quick_cfg()
    };
    assert!(matches!(
        optimise_excitation(&model, &base, &cfg),
        Err(IdentError::Config {
            what: "harmonics",
            ..
        })
    ));
    let cfg = ExcitationConfig {
        accel_limit: vec![1.0; 4],
        ..quick_cfg()
    };
    assert!(matches!(
        optimise_excitation(&model, &base, &cfg),
        Err(IdentError::Shape { .. })
    ));
    // A centre outside the lift's travel leaves no room to move.
    let cfg = ExcitationConfig {
        center: Some(vec![0.5, 0.0, 0.0, 0.0, 0.0]),
        ..quick_cfg()
    };
    match optimise_excitation(&model, &base, &cfg) {
        Err(IdentError::NoExcitation { reason }) => assert!(reason.contains("joint 1"), "{reason}"),
        other => panic!("expected NoExcitation, got {other:?}"),
    }
}
