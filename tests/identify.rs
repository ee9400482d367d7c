//! `anat identify` run as a process: identification on the perturbed ANAT
//! plant (tests/data/urdf/anat_perturbed.urdf, scripts/perturb_anat_urdf.py),
//! from its own data and from a telemetry-layout log, and its bad input. The
//! runs that simulate the excitation are skipped in unoptimised builds.

mod common;
use common::*;

use anat_core::regressor::{param_count, Params};
use anat_core::{Model, UrdfModel, UrdfOptions};
use anat_ident::{is_consistent, BaseConfig, BaseParams};
use nalgebra::DVector;
use std::path::{Path, PathBuf};

fn perturbed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/urdf/anat_perturbed.urdf")
}

/// Rows of a CSV as (header, cells).
fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let h = lines.next().unwrap().split(',').map(String::from).collect();
    (
        h,
        lines
            .map(|l| l.split(',').map(String::from).collect())
            .collect(),
    )
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|x| x == name)
        .unwrap_or_else(|| panic!("{name} in {h:?}"))
}

#[test]
fn help_explains_the_command() {
    let o = run(&["identify", "--help"]);
    assert!(o.status.success());
    let h = String::from_utf8_lossy(&o.stdout);
    for s in [
        "--from",
        "--plant-urdf",
        "--validate-from",
        "identified.urdf",
        "base_params.csv",
        "drake:rotor_inertia",
        "tau1_<unit>",
        "[default: realistic]",
        "physically consistent",
    ] {
        assert!(h.contains(s), "`{s}` missing from\n{h}");
    }
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates 56 s of the plant at 10 kHz: run `cargo test --release`"
)]
fn identifies_the_perturbed_plant_and_predicts_held_out_torques() {
    let dir = tmp("identify", "sim");
    let out = dir.join("id");
    let o = run(&[
        "identify",
        "--plant-urdf",
        perturbed().to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let png = std::fs::read(out.join("validation.png")).unwrap();
    assert!(png.len() > 20_000 && &png[1..4] == b"PNG");
    assert!(out.join("validation.svg").is_file());
    // Held-out prediction within 5 % of RMS per joint (realistic sensing),
    // better than the nominal model on every joint.
    let (h, rows) = csv(&out.join("validation.csv"));
    assert_eq!(rows.len(), 5);
    for r in &rows {
        let p: f64 = r[col(&h, "percent")].parse().unwrap();
        let n: f64 = r[col(&h, "nominal_percent")].parse().unwrap();
        assert!(p <= 5.0 && p < n, "joint {}: {p} % (nominal {n} %)", r[0]);
    }
    // The written model loads, is consistent, and its base parameters are the
    // plant's (those the data determine well).
    let id: Model<5> =
        Model::from_urdf_file(out.join("identified.urdf"), &UrdfOptions::default()).unwrap();
    let pid = Params::from_model(&id);
    assert!(is_consistent(&pid));
    let opts = UrdfOptions::default()
        .with_tip("tool")
        .lock("joint6", 0.0)
        .lock("joint7", 0.0);
    let plant: Model<5> = UrdfModel::from_file(perturbed(), &opts)
        .unwrap()
        .build()
        .unwrap();
    let nominal = Model::<5>::anat();
    let base = BaseParams::find(&nominal, &BaseConfig::default()).unwrap();
    let beta = |m: &Model<5>| {
        let mut v = vec![0.0; param_count(5)];
        Params::from_model(m).write_to(&mut v).unwrap();
        base.project(&DVector::from_vec(v))
    };
    let (bp, bi) = (beta(&plant), beta(&id));
    let (h, rows) = csv(&out.join("base_params.csv"));
    assert_eq!(rows.len(), base.len());
    let mut checked = 0;
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0], base.names[k]);
        let value: f64 = r[col(&h, "value")].parse().unwrap();
        let rel_std: f64 = r[col(&h, "rel_std_pct")].parse().unwrap();
        // The URDF carries the consistent fit of the table's estimate.
        assert!(
            (bi[k] - value).abs() <= 2e-3 * value.abs().max(1e-3),
            "{}: URDF {} vs table {value}",
            r[0],
            bi[k]
        );
        let e = (value - bp[k]).abs() / bp[k].abs();
        // Well excited (relative std ≤ 0.5 %): within 2 % of the plant's.
        // Measured worst otherwise: fv_2, std 0.66 %, 2.03 % off.
        if rel_std <= 0.5 {
            assert!(
                e <= 0.02,
                "{}: {value} vs plant {} ({:.2} %)",
                r[0],
                bp[k],
                100.0 * e
            );
            checked += 1;
        }
        if rel_std <= 1.0 {
            assert!(
                e <= 0.03,
                "{}: {value} vs plant {} ({:.2} %)",
                r[0],
                bp[k],
                100.0 * e
            );
        }
    }
    assert!(checked >= 20, "{checked} well-excited base parameters");

    // From the data it wrote, as is and in `anat run`'s telemetry layout:
    // the same estimate.
    let again = dir.join("again");
    let data = out.join("data.csv");
    let o = run(&[
        "identify",
        "--from",
        data.to_str().unwrap(),
        "--period",
        "8",
        "--no-plot",
        "--out",
        again.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let (dh, drows) = csv(&data);
    let tele = dir.join("telemetry.csv");
    let units = ["m", "rad", "rad", "rad", "rad"];
    let mut t = String::from("cycle,t_s,wall_s");
    for (name, suffix) in [("q", ""), ("v", "_s"), ("q_d", "")] {
        for (j, u) in units.iter().enumerate() {
            t.push_str(&format!(",{name}{}_{u}{suffix}", j + 1));
        }
    }
    t.push_str(",tau1_N,tau2_Nm,tau3_Nm,tau4_Nm,tau5_Nm,x_m,y_m,z_m,x_d_m,y_d_m,z_d_m");
    t.push_str(",duty1,duty2,duty3,duty4,duty5,lost,busy_us,late_us\n");
    for (k, r) in drows.iter().enumerate() {
        let q = &r[1..6];
        let tau = &r[6..11];
        t.push_str(&format!("{k},{},{}", r[0], r[0]));
        for x in q.iter().chain(
            ["0"; 10]
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .iter(),
        ) {
            t.push_str(&format!(",{x}"));
        }
        for x in tau {
            t.push_str(&format!(",{x}"));
        }
        t.push_str(",0,0,0,0,0,0,0,0,0,0,0,0,0,0\n");
    }
    assert_eq!(dh[0], "t_s");
    std::fs::write(&tele, t).unwrap();
    let from_tele = dir.join("tele");
    let o = run(&[
        "identify",
        "--from",
        tele.to_str().unwrap(),
        "--period",
        "8",
        "--out",
        from_tele.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    for d in [&again, &from_tele] {
        let (h2, r2) = csv(&d.join("base_params.csv"));
        for (a, b) in rows.iter().zip(&r2) {
            let x: f64 = a[col(&h, "value")].parse().unwrap();
            let y: f64 = b[col(&h2, "value")].parse().unwrap();
            assert!(
                (x - y).abs() <= 1e-6 * x.abs().max(1e-9),
                "{}: {x} vs {y}",
                a[0]
            );
        }
    }
}

#[test]
fn bad_logs_name_the_row_and_column() {
    let dir = tmp("identify", "bad");
    // A log that does not move: nothing beyond gravity can be identified.
    let mut still = String::from(
        "t_s,q1_m,q2_rad,q3_rad,q4_rad,q5_rad,tau1_N,tau2_Nm,tau3_Nm,tau4_Nm,tau5_Nm\n",
    );
    for k in 0..2000 {
        still.push_str(&format!(
            "{:.3},0,0.4,0.5,0.5,0.4,45,0,0,0,0\n",
            k as f64 * 1e-3
        ));
    }
    let cases: Vec<(&str, String, Vec<&str>)> = vec![
        (
            "nan.csv",
            still.replacen("45,0,0,0,0\n0.005", "45,NaN,0,0,0\n0.005", 1),
            vec!["row 6", "tau2_Nm", "not finite"],
        ),
        (
            "missing.csv",
            still.replace(",tau5_Nm", ""),
            vec!["missing column `tau5_Nm`"],
        ),
        (
            "unit.csv",
            still.replace("q1_m", "q1_rad"),
            vec!["q1_rad", "wrong unit", "q1_m"],
        ),
        (
            "ms.csv",
            still.replacen("\n0.010,", "\n10.000,", 1),
            vec!["row 12", "t_s", "constant period"],
        ),
        (
            "still.csv",
            still.clone(),
            vec!["poor excitation", "cannot identify"],
        ),
    ];
    for (name, text, want) in cases {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        let out = dir.join(format!("out-{name}"));
        let o = run(&[
            "identify",
            "--from",
            p.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(o.status.code(), Some(2), "{name}");
        let e = stderr(&o);
        for w in want {
            assert!(e.contains(w), "{name}: `{w}` not in {e}");
        }
        // Nothing written on error.
        assert!(!out.join("identified.urdf").exists(), "{name}");
    }
}
