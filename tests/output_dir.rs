//! `anat` owns its output folder: a second run replaces the first run's files
//! (never a mix), leaves other commands' and the user's files alone, and
//! refuses to overwrite a file it did not write. Runs the binary.

mod common;
use common::*;

use std::path::Path;

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// The files a `simulate` run writes for `controllers`, with plots: written
/// out by hand from the README's list, not from the binary's code.
fn simulate_files(controllers: &[&str]) -> Vec<String> {
    let mut v = vec![
        "comparison.png".to_string(),
        "comparison.svg".into(),
        "summary.csv".into(),
    ];
    for c in controllers {
        v.push(format!("{c}.csv"));
        for f in ["joints", "joint_errors", "workspace"] {
            v.push(format!("{c}_{f}.png"));
            v.push(format!("{c}_{f}.svg"));
        }
    }
    v
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "simulates and plots; unoptimised builds are slow: run `cargo test --release`"
)]
fn a_second_run_replaces_the_first_and_keeps_what_anat_did_not_write() {
    let dir = tmp_path("outdir", "replace");
    let d = dir.to_str().unwrap();
    let short = ["--duration", "0.2", "--preset", "ideal", "--out", d];
    let with = |extra: &[&'static str]| -> Vec<&str> {
        let mut a: Vec<&str> = extra.to_vec();
        a.extend(short);
        a
    };

    let o = run(&with(&["-c", "hierarchical,pd_gravity"]));
    assert!(o.status.success());
    let mut want = simulate_files(&["hierarchical", "pd_gravity"]);
    want.push(".anat-manifest".into());
    want.sort();
    assert_eq!(names(&dir), want);

    // A sweep and a user's file in the same folder.
    let o = run(&with(&[
        "sweep",
        "--levels",
        "0",
        "-c",
        "hierarchical",
        "--no-plot",
    ]));
    assert!(o.status.success());
    std::fs::write(dir.join("notes.txt"), "the user's").unwrap();

    // Fewer controllers: pd_gravity's 7 files go, the sweep and notes stay.
    let o = run(&with(&["-c", "hierarchical"]));
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("warning") && err.contains("notes.txt") && !err.contains("sweep.csv"),
        "{err}"
    );
    let mut want = simulate_files(&["hierarchical"]);
    want.extend([".anat-manifest", "notes.txt", "sweep.csv"].map(String::from));
    want.sort();
    assert_eq!(names(&dir), want);
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "the user's"
    );

    // The sweep again, with plots: simulate's files stay.
    let o = run(&with(&["sweep", "--levels", "0", "-c", "pd_gravity"]));
    assert!(o.status.success());
    want.extend(["sweep.png", "sweep.svg"].map(String::from));
    want.sort();
    assert_eq!(names(&dir), want);
}

#[test]
fn help_says_who_owns_the_output_folder() {
    for args in [&["--help"][..], &["sweep", "--help"][..]] {
        let o = run(args);
        assert!(o.status.success());
        let h = String::from_utf8_lossy(&o.stdout);
        assert!(
            h.contains(".anat-manifest") && h.contains("did not write"),
            "{h}"
        );
    }
}

#[test]
fn a_file_anat_did_not_write_is_not_overwritten_and_nothing_runs() {
    let dir = tmp_path("outdir", "clash");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("summary.csv"), "the user's").unwrap();
    let o = run(&[
        "-c",
        "hierarchical",
        "--duration",
        "0.05",
        "--no-plot",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("summary.csv") && err.contains("did not write"),
        "{err}"
    );
    // Refused before simulating: no table, no file.
    assert!(!String::from_utf8_lossy(&o.stdout).contains("simulation:"));
    assert_eq!(names(&dir), ["summary.csv"]);
    assert_eq!(
        std::fs::read_to_string(dir.join("summary.csv")).unwrap(),
        "the user's"
    );
}
