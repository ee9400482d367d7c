//! What the tests that run the `anat` binary share.
// Each test crate uses its own subset.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_anat"))
}

/// A fresh, empty folder `<prefix>-<name>` under cargo's test scratch space.
pub fn tmp(prefix: &str, name: &str) -> PathBuf {
    let d = tmp_path(prefix, name);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Like [`tmp`], but the folder does not exist yet.
pub fn tmp_path(prefix: &str, name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("{prefix}-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// Run `anat args…`, echoing its output for a failing test's log.
pub fn run(args: &[&str]) -> Output {
    let out = bin().args(args).output().expect("run anat");
    eprintln!(
        "$ anat {}\n--- stdout\n{}--- stderr\n{}",
        args.join(" "),
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Its standard error as text.
pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}
