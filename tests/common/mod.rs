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

/// A running `anat mcu-sim` (killed on drop) and the pty it prints first.
pub struct McuSim {
    child: std::process::Child,
    /// The pseudo-terminal to point `--port` at.
    pub path: String,
}

impl McuSim {
    /// `anat mcu-sim args…`, once it has printed `pty: PATH`.
    pub fn start(args: &[&str]) -> McuSim {
        use std::io::BufRead;
        let mut child = bin()
            .arg("mcu-sim")
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .expect("spawn anat mcu-sim");
        let out = child.stdout.take().expect("stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        // Keep reading, so that the emulator never blocks on a full pipe.
        std::thread::spawn(move || {
            for l in std::io::BufReader::new(out).lines().map_while(Result::ok) {
                let _ = tx.send(l);
            }
        });
        let first: String = rx
            .recv_timeout(std::time::Duration::from_secs(10))
            .expect("mcu-sim prints its first line");
        let path = first
            .strip_prefix("pty: ")
            .unwrap_or_else(|| panic!("first line is `pty: PATH`, got {first:?}"))
            .to_string();
        McuSim { child, path }
    }
}

impl Drop for McuSim {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
