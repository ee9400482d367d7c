//! `--plant-urdf`: the simulated robot from its own URDF (`anat`, `anat
//! sweep`, `anat mcu-sim`), run as a process. The runs that simulate seconds
//! are skipped in unoptimised builds.

mod common;
use common::*;

use std::path::{Path, PathBuf};

fn anat_urdf() -> String {
    std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/anat-core/models/anat.urdf"),
    )
    .unwrap()
}

fn perturbed() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/urdf/anat_perturbed.urdf")
}

/// Multiply the numbers of attribute `attr` (everywhere it occurs) by `s`.
fn scale_attr(text: &str, attr: &str, s: f64) -> String {
    let key = format!(" {attr}=\"");
    let mut out = String::new();
    let mut rest = text;
    while let Some(i) = rest.find(&key) {
        let start = i + key.len();
        let end = start + rest[start..].find('"').unwrap();
        let v: f64 = rest[start..end].parse().unwrap();
        out.push_str(&rest[..start]);
        out.push_str(&format!("{:?}", v * s));
        rest = &rest[end..];
    }
    out.push_str(rest);
    out
}

/// The ANAT URDF with masses and inertias × `s` (the `<mass value>` only:
/// limits use other attribute names) and the embedded armature declared as
/// drives (rotor inertia behind a 100:1 gear).
fn scaled_anat(s: f64) -> String {
    let mut t = anat_urdf().replace("<mass value=\"", "<mass mvalue=\"");
    for a in ["mvalue", "ixx", "iyy", "izz", "ixy", "ixz", "iyz"] {
        t = scale_attr(&t, a, s);
    }
    t = t.replace("<mass mvalue=\"", "<mass value=\"");
    let mut drives = String::new();
    for (j, a) in [
        ("joint1", 0.5),
        ("joint2", 0.05),
        ("joint3", 0.05),
        ("joint4", 0.05),
        ("joint5", 0.02),
    ] {
        drives.push_str(&format!(
            "<transmission name=\"{j}_t\"><joint name=\"{j}\"/><actuator name=\"{j}_m\">\
             <drake:rotor_inertia value=\"{:?}\"/><drake:gear_ratio value=\"100\"/></actuator></transmission>\n",
            a / 1e4
        ));
    }
    t.replace(
        "<robot name=\"anat\">",
        "<robot name=\"anat\" xmlns:drake=\"http://drake.mit.edu\">",
    )
    .replace("</robot>", &format!("{drives}</robot>"))
}

fn ws_rms(dir: &Path, ctl: &str) -> f64 {
    let text = std::fs::read_to_string(dir.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "ws_rms_m").unwrap();
    let row = lines.find(|l| l.starts_with(&format!("{ctl},"))).unwrap();
    row.split(',').nth(col).unwrap().parse().unwrap()
}

#[test]
fn a_plant_with_other_joints_is_refused_naming_both() {
    let dir = tmp("plant", "names");
    let bad = dir.join("renamed.urdf");
    std::fs::write(&bad, anat_urdf().replace("\"joint3\"", "\"elbow\"")).unwrap();
    let b = bad.to_str().unwrap();
    for args in [
        vec!["--plant-urdf", b, "--duration", "0.1", "--no-plot", "--out"],
        vec!["mcu-sim", "--plant-urdf", b, "--duration", "0.1"],
    ] {
        let mut args = args.clone();
        let out = dir.join("o");
        if args[0] != "mcu-sim" {
            args.push(out.to_str().unwrap());
        }
        let o = run(&args);
        assert_eq!(o.status.code(), Some(2));
        let e = String::from_utf8_lossy(&o.stderr);
        assert!(
            e.contains("renamed.urdf")
                && e.contains("joint1, joint2, elbow, joint4, joint5")
                && e.contains("joint1, joint2, joint3, joint4, joint5")
                && e.contains("embedded ANAT"),
            "{e}"
        );
    }
    let o = run(&["--plant-urdf", dir.join("none.urdf").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("none.urdf"));
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates seconds; unoptimised builds are ~500x slower: run `cargo test --release`"
)]
fn a_heavier_plant_urdf_is_the_mismatch_and_mismatch_still_applies() {
    let dir = tmp("plant", "heavier");
    let heavy = dir.join("heavy.urdf");
    std::fs::write(&heavy, scaled_anat(1.5)).unwrap();
    let h = heavy.to_str().unwrap();
    let go = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec![
            "-c",
            "hierarchical",
            "--duration",
            "1",
            "--no-plot",
            "--out",
        ];
        args.push(out.to_str().unwrap());
        args.extend_from_slice(extra);
        let o = run(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        ws_rms(&out, "hierarchical")
    };
    let nominal = go("nominal", &[]);
    let by_mismatch = go("mismatch", &["--mismatch", "0.5"]);
    let by_urdf = go("urdf", &["--plant-urdf", h]);
    // Masses and inertias × 1.5 in the file, armature as embedded: the plant
    // `--mismatch 0.5` builds (which scales inertia, not the armature).
    assert!(
        (by_urdf - by_mismatch).abs() <= 1e-6 * by_mismatch,
        "{by_urdf} vs {by_mismatch} mm"
    );
    assert!((by_urdf - nominal).abs() > 1e-3 * nominal, "{nominal} mm");
    // × 1.5 × 1.2 = × 1.8.
    let both = go("both", &["--plant-urdf", h, "--mismatch", "0.2"]);
    let direct = go("direct", &["--mismatch", "0.8"]);
    assert!((both - direct).abs() <= 1e-6 * direct, "{both} vs {direct}");
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates seconds; unoptimised builds are ~500x slower: run `cargo test --release`"
)]
fn sweep_and_mcu_sim_take_the_perturbed_plant() {
    let dir = tmp("plant", "sweep");
    let p = perturbed();
    let o = run(&[
        "sweep",
        "-c",
        "pd_gravity",
        "--levels",
        "0,0.1",
        "--duration",
        "0.5",
        "--plant-urdf",
        p.to_str().unwrap(),
        "--no-plot",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = run(&[
        "mcu-sim",
        "--lockstep",
        "--plant-urdf",
        p.to_str().unwrap(),
        "--duration",
        "0.2",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
