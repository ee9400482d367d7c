//! Round trip in simulation: a perturbed ANAT is the plant; excite, log,
//! process, estimate, and check the identified model against the plant.
mod common;
use anat_core::regressor::Params;
use anat_core::{Model, SimConfig};
use anat_ident::*;
use common::*;
use nalgebra::DVector;

struct Outcome {
    est: Estimate,
    beta_plant: DVector<f64>,
    held_out: Validation,
    consistent: bool,
}

fn round_trip(sim: SimConfig, cutoff_hz: f64, parallel: Option<f64>) -> Outcome {
    let nominal = Model::<5>::anat();
    let plant = perturbed_anat(2026);
    let base = BaseParams::find(&nominal, &BaseConfig::default()).unwrap();
    for k in 0..base.len() {
        println!("base {:>8}: {}", base.names[k], base.describe(k));
    }
    let mut xcfg = ExcitationConfig::new(5);
    xcfg.period = 8.0;
    let exc = optimise_excitation(&nominal, &base, &xcfg).unwrap();
    println!(
        "excitation: cond {:.1}, peaks {:?}",
        exc.condition, exc.peak_ratio
    );
    let log = run_excitation(&nominal, &plant, sim, &exc.trajectory, 4);
    let mut cfg = IdentConfig::default();
    cfg.process.period = Some(xcfg.period);
    cfg.process.skip_periods = 1;
    cfg.process.decimate = 5;
    cfg.process.cutoff_hz = cutoff_hz;
    cfg.parallel_cutoff_hz = parallel;
    let id = identify(&nominal, &log, &cfg).unwrap();
    let mut pi = vec![0.0; Params::<5>::LEN];
    Params::from_model(&plant).write_to(&mut pi).unwrap();
    let beta_plant = id.base.project(&DVector::from_vec(pi));
    let est = &id.estimate;
    println!("condition {:.1}, {} samples", est.condition, id.samples);
    for k in 0..id.base.len() {
        println!(
            "{:>8}: est {:+.6e} plant {:+.6e} err {:+.3}% rel std {:.4}%",
            est.names[k],
            est.beta[k],
            beta_plant[k],
            100.0 * (est.beta[k] - beta_plant[k]) / beta_plant[k].abs(),
            est.rel_std_percent[k]
        );
    }
    println!(
        "physical fit: misfit {:.2e} sigma, {:.2e} rel, {} iterations",
        id.physical.max_base_misfit_sigma, id.physical.max_base_misfit_rel, id.physical.iterations
    );
    println!(
        "fit: {:?} % (total {:.3} %)",
        id.fit.percent, id.fit.total_percent
    );
    // Held out: another excitation.
    let mut hcfg = xcfg.clone();
    hcfg.seed = 99;
    hcfg.iterations = 0;
    let held = optimise_excitation(&nominal, &base, &hcfg).unwrap();
    let hlog = run_excitation(&nominal, &plant, sim, &held.trajectory, 3);
    // Validation compares torques in the band the fit used.
    let vcfg = ProcessConfig {
        cutoff_hz: parallel.unwrap_or(cutoff_hz),
        ..cfg.process.clone()
    };
    let hs = process(&hlog, &vcfg).unwrap();
    let v = validate(&id.physical.model, &hs, cfg.base.v_eps).unwrap();
    let vn = validate(&nominal, &hs, cfg.base.v_eps).unwrap();
    println!(
        "held out: identified {:?} % (total {:.3} %)",
        v.percent, v.total_percent
    );
    println!(
        "held out: nominal    {:?} % (total {:.3} %)",
        vn.percent, vn.total_percent
    );
    let table = id.table();
    assert_eq!(table.len(), id.base.len());
    for (row, k) in table.iter().zip(0..) {
        assert_eq!(row.name, est.names[k]);
        // The consistent model reproduces the estimate it was fitted to.
        assert!((row.consistent_value - row.value).abs() <= 1e-3 * row.value.abs().max(1e-3));
    }
    Outcome {
        est: id.estimate.clone(),
        beta_plant,
        held_out: v,
        consistent: is_consistent(&id.physical.params),
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates 56 s of the plant at 10 kHz; unoptimised builds take minutes: run `cargo test --release`"
)]
fn ideal_sensing_identified_model_predicts_held_out_torques_and_matches_the_plant() {
    // Ideal sensing, with the plant's Coulomb friction on.
    let o = round_trip(
        SimConfig {
            coulomb: true,
            ..SimConfig::ideal()
        },
        30.0,
        None,
    );
    let (v, est, beta_plant) = (&o.held_out, &o.est, &o.beta_plant);
    assert!(o.consistent);
    for (j, p) in v.percent.iter().enumerate() {
        assert!(
            *p <= 1.0,
            "joint {}: held-out torque error {p:.3} % of RMS",
            j + 1
        );
    }
    for k in 0..est.beta.len() {
        if est.rel_std_percent[k] <= 1.0 {
            let e = (est.beta[k] - beta_plant[k]).abs() / beta_plant[k].abs();
            assert!(
                e <= 0.02,
                "{}: {:.3} % off the plant",
                est.names[k],
                100.0 * e
            );
        }
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates 56 s of the plant at 10 kHz; unoptimised builds take minutes: run `cargo test --release`"
)]
fn realistic_sensing_identified_model_predicts_held_out_torques_within_5_percent() {
    // Quantised encoders, Coulomb friction, saturation and torque noise that
    // the log does not see.
    // The excitation tops out at 5 / 8 s = 0.625 Hz; above a few hertz the
    // log holds the feedback's reaction to encoder noise, which the
    // quantised positions cannot resolve, so the cut-off is lower.
    let o = round_trip(SimConfig::realistic(), 4.0, None);
    assert!(o.consistent);
    for (j, p) in o.held_out.percent.iter().enumerate() {
        assert!(
            *p <= 5.0,
            "joint {}: held-out torque error {p:.3} % of RMS",
            j + 1
        );
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates 56 s of the plant at 10 kHz; unoptimised builds take minutes: run `cargo test --release`"
)]
fn realistic_sensing_with_parallel_filtering() {
    // States filtered at 20 Hz; regressor and torque filtered alike at 4 Hz.
    let o = round_trip(SimConfig::realistic(), 20.0, Some(4.0));
    assert!(o.consistent);
    for (j, p) in o.held_out.percent.iter().enumerate() {
        assert!(
            *p <= 5.0,
            "joint {}: held-out torque error {p:.3} % of RMS",
            j + 1
        );
    }
}
