//! Data processing against analytic signals and filter responses.
use anat_ident::{process, Butterworth, IdentError, Log, ProcessConfig};
use nalgebra::DMatrix;
use std::f64::consts::{PI, TAU};

/// Exact squared magnitude of the bilinear Butterworth low-pass (the analog
/// response at the pre-warped frequency); forward-backward applies it twice.
fn butter_gain2(order: usize, f: f64, fc: f64, fs: f64) -> f64 {
    let r = (PI * f / fs).tan() / (PI * fc / fs).tan();
    1.0 / (1.0 + r.powi(2 * order as i32))
}

#[test]
fn forward_backward_butterworth_has_the_analytic_gain_and_no_phase() {
    let fs = 1000.0;
    let fc = 20.0;
    let n = 2000; // 2 s: every test frequency below fits a whole number of cycles
    for order in [2, 4, 6] {
        let f = Butterworth::lowpass(order, fc, fs).unwrap();
        for freq in [1.0, 10.0, 20.0, 35.0] {
            let x: Vec<f64> = (0..n).map(|k| (TAU * freq * k as f64 / fs).sin()).collect();
            let y = f.filtfilt_periodic(&x);
            let (mut s, mut c) = (0.0, 0.0);
            for (k, v) in y.iter().enumerate() {
                let ph = TAU * freq * k as f64 / fs;
                s += v * ph.sin();
                c += v * ph.cos();
            }
            let (s, c) = (2.0 * s / n as f64, 2.0 * c / n as f64);
            let want = butter_gain2(order, freq, fc, fs);
            assert!(
                (s - want).abs() < 1e-9,
                "order {order}, {freq} Hz: gain {s} vs {want}"
            );
            assert!(c.abs() < 1e-9, "order {order}, {freq} Hz: phase term {c}");
        }
    }
    // −6 dB at the cut-off, as documented.
    assert!((butter_gain2(4, fc, fc, fs) - 0.5).abs() < 1e-15);
}

#[test]
fn filtfilt_passes_a_constant_and_rejects_bad_designs() {
    let f = Butterworth::lowpass(4, 5.0, 100.0).unwrap();
    let y = f.filtfilt(&[3.25; 50], 30);
    assert!(y.iter().all(|v| (v - 3.25).abs() < 1e-12), "{y:?}");
    assert!(matches!(
        Butterworth::lowpass(3, 5.0, 100.0),
        Err(IdentError::Config { .. })
    ));
    assert!(matches!(
        Butterworth::lowpass(4, 60.0, 100.0),
        Err(IdentError::Config { .. })
    ));
}

fn sine_log(periods: usize, quantum: f64) -> (Log, f64, f64) {
    let dt = 1e-3;
    let period = 2.0;
    let w = TAU / period;
    let n = (periods as f64 * period / dt) as usize;
    let q = DMatrix::from_fn(n, 2, |k, j| {
        let t = k as f64 * dt;
        let x = (0.5 + j as f64) * (w * t).sin();
        if quantum > 0.0 {
            (x / quantum).floor() * quantum
        } else {
            x
        }
    });
    // Torque held over each period: the value at the middle of the hold.
    let tau = DMatrix::from_fn(n, 2, |k, _| (w * (k as f64 + 0.5) * dt).cos());
    (Log { dt, q, tau }, period, w)
}

#[test]
fn periodic_processing_differentiates_and_undoes_the_hold() {
    let (log, period, w) = sine_log(3, 0.0);
    let cfg = ProcessConfig {
        period: Some(period),
        skip_periods: 1,
        cutoff_hz: 20.0,
        decimate: 7,
        ..ProcessConfig::default()
    };
    let p = process(&log, &cfg).unwrap();
    assert_eq!(p.len(), 2000_usize.div_ceil(7));
    // Attenuation of the 0.5 Hz signal by the filter is below 1e-12.
    for r in 0..p.len() {
        let t = p.t[r];
        for j in 0..2 {
            let a = 0.5 + j as f64;
            assert!((p.q[(r, j)] - a * (w * t).sin()).abs() < 1e-9);
            assert!((p.qd[(r, j)] - a * w * (w * t).cos()).abs() < 1e-5 * a * w);
            assert!((p.qdd[(r, j)] + a * w * w * (w * t).sin()).abs() < 1e-5 * a * w * w);
            // (τ_{k−1} + τ_k)/2 = cos(w t_k) cos(w dt / 2).
            let want = (w * t).cos() * (w * 0.5e-3).cos();
            assert!(
                (p.tau[(r, j)] - want).abs() < 1e-9,
                "{} vs {want}",
                p.tau[(r, j)]
            );
        }
    }
}

#[test]
fn averaging_and_filtering_reduce_encoder_quantisation() {
    let quantum = TAU / 4096.0; // 12-bit encoder
    let (log, period, w) = sine_log(4, quantum);
    let cfg = ProcessConfig {
        period: Some(period),
        cutoff_hz: 10.0,
        decimate: 1,
        ..ProcessConfig::default()
    };
    let p = process(&log, &cfg).unwrap();
    let mut worst_v: f64 = 0.0;
    for r in 0..p.len() {
        let t = p.t[r];
        worst_v = worst_v.max((p.qd[(r, 0)] - 0.5 * w * (w * t).cos()).abs());
    }
    // A raw difference is off by a whole count per sample: quantum / dt = 1.5 rad/s.
    assert!(worst_v < 0.02, "velocity error {worst_v} rad/s");
}

#[test]
fn non_periodic_processing_trims_the_edges() {
    let (log, _, w) = sine_log(2, 0.0);
    let cfg = ProcessConfig {
        trim: 100,
        decimate: 10,
        ..ProcessConfig::default()
    };
    let p = process(&log, &cfg).unwrap();
    assert_eq!(p.t[0], 0.1);
    for r in 0..p.len() {
        let t = p.t[r];
        assert!((p.qd[(r, 1)] - 1.5 * w * (w * t).cos()).abs() < 1e-3);
    }
}

#[test]
fn bad_logs_name_the_row_and_joint() {
    let (mut log, period, _) = sine_log(2, 0.0);
    log.q[(4, 1)] = f64::NAN;
    let cfg = ProcessConfig::default();
    match process(&log, &cfg) {
        Err(IdentError::NonFinite {
            signal, row, joint, ..
        }) => {
            assert_eq!((signal, row, joint), ("q", 5, 2));
        }
        other => panic!("expected NonFinite, got {other:?}"),
    }
    let (mut log, _, _) = sine_log(2, 0.0);
    log.tau[(10, 0)] = f64::INFINITY;
    let e = process(&log, &cfg).unwrap_err();
    assert_eq!(
        e.to_string(),
        "log `tau` row 11, joint 1: value inf is not finite"
    );
    let (mut log, _, _) = sine_log(2, 0.0);
    log.tau = log.tau.remove_row(3);
    assert!(matches!(
        process(&log, &cfg),
        Err(IdentError::Shape { what: "tau", .. })
    ));
    // A period that is not a whole number of samples.
    let (log, _, _) = sine_log(2, 0.0);
    let cfg = ProcessConfig {
        period: Some(period + 0.0004),
        ..cfg
    };
    assert!(matches!(
        process(&log, &cfg),
        Err(IdentError::Config { what: "period", .. })
    ));
}
