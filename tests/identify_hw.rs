//! `anat identify --port` against `anat mcu-sim --plant-urdf` as separate
//! processes over a real pseudo-terminal: the excitation through the hardware
//! loop, identification from its log, the held-out prediction bounded; and
//! the options and start-up checks that refuse a run.

mod common;
use common::*;

use anat_core::regressor::Params;
use anat_core::{Model, UrdfOptions};
use anat_ident::is_consistent;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The real-time runs one at a time (2 emulators and 2 loops on a small
/// machine lose replies).
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

fn perturbed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/urdf/anat_perturbed.urdf")
}

/// The runs need an optimised emulator (an unoptimised `anat mcu-sim`
/// integrates one 1 ms period in ~15 ms: 6 min for the identification run in
/// lockstep, and no real time). Prints why it skips.
fn skip_in_debug(test: &str) -> bool {
    if cfg!(debug_assertions) {
        eprintln!(
            "{test}: skipped in a debug build (the emulated plant cannot keep up with 1 kHz \
             unoptimised); run `cargo test --release --test identify_hw`"
        );
        return true;
    }
    false
}

/// Per joint: (identified %, nominal %) from validation.csv.
fn validation(dir: &Path) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(dir.join("validation.csv")).unwrap();
    let mut lines = text.lines();
    let h: Vec<&str> = lines.next().unwrap().split(',').collect();
    let c = |n: &str| h.iter().position(|x| *x == n).unwrap();
    let (p, n) = (c("percent"), c("nominal_percent"));
    lines
        .map(|l| {
            let r: Vec<&str> = l.split(',').collect();
            (r[p].parse().unwrap(), r[n].parse().unwrap())
        })
        .collect()
}

#[test]
fn identifies_the_perturbed_plant_through_the_hardware_loop() {
    if skip_in_debug("identifies_the_perturbed_plant_through_the_hardware_loop") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // In lockstep (the emulator's plant advances one period per round of
    // set-points, the host waits for every reply): what this test checks is
    // the identification through the loop's data path, which a machine that
    // holds the host back for tens of milliseconds must not decide (in real
    // time on a noisy VM: 576 deadline misses and 883 lost replies in a run,
    // and a held-out error over the bound). The loop's real-time holding is
    // tests/hw_loop.rs's.
    let emu = McuSim::start(&["--lockstep", "--plant-urdf", perturbed().to_str().unwrap()]);
    let out = tmp_path("identify-hw", "run");
    // A shortened excitation: 4 s period, 3 periods (the first settles) and 2
    // held out, 23.7 s of the plant's time with the moves from and to rest.
    let o = run(&[
        "identify",
        "--port",
        &emu.path,
        "--free-run",
        // Free run's state-age bound is 500 ms, which the watchdog must exceed.
        "--watchdog-ms",
        "1000",
        "--period",
        "4",
        "--periods",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // Held-out torque error per joint, % of the torque's RMS. Measured in real
    // time (2026-12-16, 4 runs): identified 0.35–0.38 / 1.04–1.20 / 1.07–1.36 /
    // 1.31–2.33 / 7.16–7.80 against nominal 5.2 / 5.0–5.4 / 8.3–8.4 /
    // 19.6–19.9 / 35.3–36.1; in lockstep (2026-12-21): 0.37 / 1.03 / 1.08 /
    // 0.88 / 6.74 against 3.64 / 3.70 / 7.53 / 14.72 / 29.09. The bounds are
    // about 2× the worst run (2.6× on joint 1, whose error is small in N); the
    // identified model must also halve the nominal model's error on every joint.
    let bound = [1.0, 2.5, 2.5, 5.0, 15.0];
    let v = validation(&out);
    assert_eq!(v.len(), 5);
    for (j, (&(p, n), b)) in v.iter().zip(bound).enumerate() {
        assert!(p <= b, "joint {}: {p} % > {b} % (nominal {n} %)", j + 1);
        assert!(p < 0.5 * n, "joint {}: {p} % vs nominal {n} %", j + 1);
    }
    // What it wrote: a consistent model that loads, and the run's telemetry
    // in `anat run`'s layout, which `--from` reads.
    let id: Model<5> =
        Model::from_urdf_file(out.join("identified.urdf"), &UrdfOptions::default()).unwrap();
    assert!(is_consistent(&Params::from_model(&id)));
    let tele = std::fs::read_to_string(out.join("telemetry.csv")).unwrap();
    assert!(tele.starts_with("cycle,t_s,wall_s,q1_m,"));
    assert!(
        tele.lines().count() > 20_000,
        "{} rows",
        tele.lines().count()
    );
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("hardware loop: cycles"), "{s}");
}

#[test]
fn a_run_away_from_the_rest_posture_is_refused_with_the_loops_code() {
    if skip_in_debug("a_run_away_from_the_rest_posture_is_refused_with_the_loops_code") {
        return;
    }
    // The emulated arm stands at the ANAT's rest posture; a --q-rest 0.1 m
    // higher on the lift is not where it is: start-up refuses (exit 3) and
    // nothing is written.
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let emu = McuSim::start(&["--rt"]);
    let out = tmp_path("identify-hw", "away");
    let o = run(&[
        "identify",
        "--port",
        &emu.path,
        "--q-rest",
        "0.1,0.4,0.5,0.5,0.4",
        "--period",
        "4",
        "--harmonics",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("joint 1") && e.contains("rest posture"), "{e}");
    assert!(!out.join("identified.urdf").exists());
}

#[test]
fn port_options_that_contradict_are_refused() {
    let out = tmp_path("identify-hw", "bad");
    for (args, want) in [
        (
            vec!["--port", "/dev/null", "--from", "x.csv"],
            "--from identifies from a log",
        ),
        (
            vec!["--port", "/dev/null", "--plant-urdf", "x.urdf"],
            "anat mcu-sim --plant-urdf",
        ),
    ] {
        let mut a = vec!["identify", "--out", out.to_str().unwrap()];
        a.extend(args);
        let o = run(&a);
        assert_eq!(o.status.code(), Some(2));
        assert!(stderr(&o).contains(want), "{}", stderr(&o));
    }
    // A port that does not exist: the loop's start-up code, 3.
    let o = run(&[
        "identify",
        "--port",
        "/dev/anat-no-such-port",
        "--period",
        "2",
        "--harmonics",
        "2",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot open /dev/anat-no-such-port"));
    let o = run(&["identify", "--help"]);
    let h = String::from_utf8_lossy(&o.stdout);
    for s in [
        "--port",
        "--home-at-rest",
        "--max-state-age-ms",
        "telemetry.csv",
    ] {
        assert!(h.contains(s), "`{s}` missing from\n{h}");
    }
}
