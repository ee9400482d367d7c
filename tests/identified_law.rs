//! The paper's experiment on an identified model (issue 11, item 9): `anat
//! identify` on a plant that differs from the model, then `anat --urdf
//! DIR/identified.urdf --plant-urdf PLANT` with no other option. The
//! identified URDF carries the experiment (tip, locked joints, rest posture,
//! gains), and the hierarchical law, eq. (24) with the model's viscous and
//! Coulomb friction and no robust term, tracks to ≤ 2 mm workspace RMS where
//! the nominal model does not. Skipped in unoptimised builds (each plant is
//! 56 s of identification and 5 × 16 s of experiment at 10 kHz).

mod common;
use common::*;

use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/urdf")
        .join(name)
}

/// Per controller, its metric columns of `summary.csv`.
type Metrics = Vec<(String, Vec<f64>)>;

/// Every metric column of `summary.csv` (up to the timing), per controller.
fn metrics(dir: &Path) -> Metrics {
    let text = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let h: Vec<&str> = lines.next().unwrap().split(',').collect();
    let end = h.iter().position(|c| *c == "steps").unwrap();
    lines
        .map(|l| {
            let c: Vec<&str> = l.split(',').collect();
            let v = c[1..=end].iter().map(|x| x.parse().unwrap()).collect();
            (c[0].to_string(), v)
        })
        .collect()
}

/// Workspace RMS [m] of `law` (column 2 of summary.csv: ws_rms_m).
fn ws_rms(m: &Metrics, law: &str) -> f64 {
    m.iter().find(|(n, _)| n == law).unwrap().1[1]
}

fn simulate(dir: &Path, args: &[&str]) -> Metrics {
    let mut a = args.to_vec();
    a.extend(["--no-plot", "--out", dir.to_str().unwrap()]);
    let o = run(&a);
    assert!(o.status.success(), "{}", stderr(&o));
    metrics(dir)
}

/// Identify on `plant`, run the experiment with the nominal and the
/// identified model on it; (nominal, identified) workspace RMS per law.
fn nominal_and_identified(name: &str, plant: &Path) -> (Metrics, Metrics) {
    let dir = tmp("identified_law", name);
    let id = dir.join("id");
    let p = plant.to_str().unwrap();
    let o = run(&[
        "identify",
        "--plant-urdf",
        p,
        "--no-plot",
        "--out",
        id.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let urdf = id.join("identified.urdf");
    let nominal = simulate(&dir.join("nominal"), &["--plant-urdf", p]);
    let identified = simulate(
        &dir.join("identified"),
        &["--urdf", urdf.to_str().unwrap(), "--plant-urdf", p],
    );
    // What the file carries is the embedded ANAT's experiment: the same run
    // with every one of its options spelled out gives the same numbers.
    let spelled = simulate(
        &dir.join("spelled"),
        &[
            "--urdf",
            urdf.to_str().unwrap(),
            "--tip",
            "tool",
            "--q-rest",
            "0,0.4,0.5,0.5,0.4",
            "--kp",
            "100,35,20,25,20",
            "--kd",
            "100,1.85,2,4,4",
            "--plant-urdf",
            p,
            "--plant-lock",
            "joint6=0,joint7=0",
        ],
    );
    assert_eq!(
        identified, spelled,
        "the carried experiment differs from the embedded one"
    );
    for law in [
        "hierarchical",
        "hierarchical_robust",
        "pd_gravity",
        "computed_torque",
        "slotine_li",
    ] {
        eprintln!(
            "{name}: {law}: workspace RMS nominal {:.3} mm, identified {:.3} mm",
            1e3 * ws_rms(&nominal, law),
            1e3 * ws_rms(&identified, law)
        );
    }
    (nominal, identified)
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "identifies and runs 2 plants at 10 kHz (about a minute in release): run `cargo test --release`"
)]
fn the_hierarchical_law_on_the_identified_model_tracks_to_two_millimetres() {
    // The corner of the bounds (masses and inertias +30 %, friction
    // ×2, frames moved): the nominal model leaves the lift 0.1 m short.
    // Measured: nominal 105 mm, identified 0.13 mm.
    let (nominal, identified) = nominal_and_identified("heavy", &data("anat_heavy.urdf"));
    let (n, i) = (
        ws_rms(&nominal, "hierarchical"),
        ws_rms(&identified, "hierarchical"),
    );
    assert!(n >= 10e-3, "nominal model: {:.3} mm", 1e3 * n);
    assert!(i <= 2e-3, "identified model: {:.3} mm", 1e3 * i);
    // The random perturbation inside the same bounds: the nominal model's
    // friction and gravity errors partly cancel there (measured 5.2 mm, below
    // the 10 mm), the identified model tracks as well (0.13 mm).
    let (nominal, identified) = nominal_and_identified("perturbed", &data("anat_perturbed.urdf"));
    let (n, i) = (
        ws_rms(&nominal, "hierarchical"),
        ws_rms(&identified, "hierarchical"),
    );
    assert!(i <= 2e-3, "identified model: {:.3} mm", 1e3 * i);
    assert!(
        i < 0.2 * n,
        "identified {:.3} mm vs nominal {:.3} mm",
        1e3 * i,
        1e3 * n
    );
}
