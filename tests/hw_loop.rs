//! `anat run` against `anat mcu-sim` as separate processes over a real
//! pseudo-terminal: the emulator killed mid-run, the host killed mid-run,
//! Ctrl-C, a node that never answers, a port that does not exist, a short
//! completed run, bad options and an unwritable telemetry file: every exit
//! code of `anat run --help` that needs the process (0–5 and 1, 2; 6–8 are
//! reached in `crates/anat-hw/tests/hwloop.rs` against the in-process emulator).
//!
//! Both processes ask for SCHED_FIFO (their default; normal priority with a
//! one-line note where refused): on a loaded 2-core machine a normal-priority
//! 1 kHz loop can lose replies. The tests run one at a time.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::sync::Mutex;
use std::thread;
use std::time::{Duration, Instant};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

const BIN: &str = env!("CARGO_BIN_EXE_anat");

/// The real-time runs need optimised binaries: an unoptimised `anat mcu-sim`
/// integrates one 1 ms period of its plant in ~15 ms, so the host sees lost
/// replies. Prints why it skips.
fn skip_in_debug(test: &str) -> bool {
    if cfg!(debug_assertions) {
        eprintln!(
            "{test}: skipped in a debug build (the emulated plant cannot keep up with 1 kHz \
             unoptimised); run `cargo test --release --test hw_loop`"
        );
        return true;
    }
    false
}

/// A running `anat mcu-sim` and its stdout lines.
struct Emu {
    child: Child,
    lines: Receiver<String>,
    path: String,
}

fn mcu_sim(extra: &[&str]) -> Emu {
    spawn_mcu_sim(&[&["--rt"], extra].concat())
}

/// `anat mcu-sim` with exactly `args`.
fn spawn_mcu_sim(args: &[&str]) -> Emu {
    let mut child = Command::new(BIN)
        .arg("mcu-sim")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn anat mcu-sim");
    let out = child.stdout.take().expect("stdout");
    let (tx, lines) = channel();
    thread::spawn(move || {
        for l in BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send(l).is_err() {
                break;
            }
        }
    });
    let first = lines
        .recv_timeout(Duration::from_secs(10))
        .expect("mcu-sim prints its first line");
    let path = first
        .strip_prefix("pty: ")
        .unwrap_or_else(|| panic!("first line is `pty: PATH`, got {first:?}"))
        .to_string();
    Emu { child, lines, path }
}

impl Emu {
    /// Lines until one satisfies `pred` (returned), or the timeout.
    fn wait_for(&self, timeout: Duration, pred: impl Fn(&str) -> bool) -> Vec<String> {
        let end = Instant::now() + timeout;
        let mut seen = Vec::new();
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(l) => {
                    let hit = pred(&l);
                    seen.push(l);
                    if hit {
                        return seen;
                    }
                }
                Err(_) => break,
            }
        }
        panic!("timed out; emulator said: {seen:#?}");
    }

    fn rest(&self, timeout: Duration) -> Vec<String> {
        let end = Instant::now() + timeout;
        let mut seen = Vec::new();
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok(l) => seen.push(l),
                Err(_) => break,
            }
        }
        seen
    }
}

impl Drop for Emu {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn host(port: &str, extra: &[&str], csv: &std::path::Path) -> Child {
    Command::new(BIN)
        .args(["run", "--rt", "--port", port, "--telemetry"])
        .arg(csv)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn anat run")
}

fn finish(mut child: Child, timeout: Duration) -> (i32, String) {
    let end = Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("wait") {
            let mut err = String::new();
            if let Some(mut e) = child.stderr.take() {
                let _ = std::io::Read::read_to_string(&mut e, &mut err);
            }
            return (status.code().unwrap_or(-1), err);
        }
        if Instant::now() > end {
            let _ = child.kill();
            panic!("process did not exit within {timeout:?}");
        }
        thread::sleep(Duration::from_millis(10));
    }
}

fn signal(child: &Child, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill")
        .success();
    assert!(ok, "kill {sig}");
}

fn tmp(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("anat-hw-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// Runs a fault scenario until the loop was running when the fault came, at
/// most 3 times. `attempt` returns `Err(why)` when the loop had stopped by
/// itself first (the stop rule or a node's watchdog acting: on a machine that
/// holds the processes back for tens of milliseconds it may), and the
/// scenario is tried again, saying why; its assertions are made on the first
/// attempt that got there. A loop that never gets there fails the test.
fn with_running_loop(name: &str, mut attempt: impl FnMut() -> Result<(), String>) {
    let mut why = Vec::new();
    for i in 1..=3 {
        match attempt() {
            Ok(()) => return,
            Err(w) => {
                eprintln!("{name}: attempt {i}: the loop stopped by itself before the fault: {w}");
                why.push(w);
            }
        }
    }
    panic!("{name}: in 3 attempts the loop never ran until the fault: {why:#?}");
}

/// The loop's own stop (the stop rule or a node's fault), if `err` reports one.
fn stopped_by_itself(err: &str) -> Option<String> {
    err.lines()
        .find(|l| l.starts_with("error: link lost: no reply") || l.contains(" fault at cycle "))
        .map(str::to_string)
}

/// `h` if it still runs; else why it stopped by itself (for [`with_running_loop`]).
fn still_running(mut h: Child) -> Result<Child, String> {
    if h.try_wait().expect("wait").is_none() {
        return Ok(h);
    }
    let (_, err) = finish(h, Duration::from_secs(1));
    Err(stopped_by_itself(&err).unwrap_or(err))
}

/// The number after `key` in `s`.
fn number_after(s: &str, key: &str) -> Option<u64> {
    let at = s.find(key)? + key.len();
    let digits: String = s[at..].chars().take_while(char::is_ascii_digit).collect();
    digits.parse().ok()
}

/// The emulator is killed mid-run: the host notices within 3 cycles (the
/// closed port is a transport error, well within the 50 ms watchdog), sends
/// no further set-point, exits 5 with a clear message.
#[test]
fn emulator_killed_mid_run() {
    if skip_in_debug("emulator_killed_mid_run") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    with_running_loop("emulator_killed_mid_run", || {
        let mut emu = mcu_sim(&[]);
        let csv = tmp("killed_emu.csv");
        // Default options: the dead line stops the run at once (a transport
        // error), not the state-age bound.
        let h = host(&emu.path, &["--duration", "10"], &csv);
        emu.wait_for(Duration::from_secs(10), |l| l.contains("node 3: enabled"));
        thread::sleep(Duration::from_millis(1000));
        let h = still_running(h)?;
        emu.child.kill().unwrap();
        let killed = Instant::now();
        let (code, err) = finish(h, Duration::from_secs(10));
        eprintln!(
            "host exited {code} {:?} after the kill:\n{err}",
            killed.elapsed()
        );
        assert_eq!(code, 5, "exit code 5 = link lost");
        let line = err
            .lines()
            .find(|l| l.starts_with("error: link lost"))
            .expect("a clear message");
        let last = number_after(line, "in cycle ").expect("last good cycle");
        let stopped = number_after(line, "stopped in cycle ").expect("stop cycle");
        if line.starts_with("error: link lost: no reply") && stopped - last > 3 {
            // Aging before the kill: the stop rule was already under way.
            return Err(line.to_string());
        }
        assert!(stopped >= last && stopped - last <= 3, "{line}");
        assert!(last > 500, "ran a while before the kill: {line}");
        // The telemetry ends before the stop cycle: nothing was sent after it.
        let text = std::fs::read_to_string(&csv).unwrap();
        let last_row: u64 = text
            .lines()
            .last()
            .and_then(|l| l.split(',').next())
            .and_then(|c| c.parse().ok())
            .unwrap();
        assert!(last_row < stopped, "last row {last_row}, stop {stopped}");
        assert!(err.contains("safe stop"), "{err}");
        Ok(())
    });
}

/// The host is killed mid-run: every node's watchdog turns its PWM off
/// within the 50 ms timeout (+ 5 ms of scheduling slack) and latches the fault.
#[test]
fn host_killed_watchdog_turns_pwm_off() {
    if skip_in_debug("host_killed_watchdog_turns_pwm_off") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let mut emu = None;
    with_running_loop("host_killed_watchdog_turns_pwm_off", || {
        let e = mcu_sim(&[]);
        let csv = tmp("killed_host.csv");
        let h = host(&e.path, &["--duration", "10", "--watchdog-ms", "50"], &csv);
        e.wait_for(Duration::from_secs(10), |l| l.contains("node 3: enabled"));
        thread::sleep(Duration::from_millis(800));
        let mut h = still_running(h)?;
        h.kill().unwrap();
        let _ = h.wait();
        emu = Some(e);
        Ok(())
    });
    let emu = emu.expect("a run killed while running");
    let mut trips = Vec::new();
    for _ in 0..3 {
        let seen = emu.wait_for(Duration::from_secs(5), |l| l.contains("watchdog expired"));
        let l = seen.last().unwrap().clone();
        eprintln!("{l}");
        let ms: f64 = l
            .split("no command for ")
            .nth(1)
            .and_then(|r| r.split(" ms").next())
            .and_then(|v| v.parse().ok())
            .unwrap();
        trips.push(ms);
    }
    for ms in &trips {
        assert!(
            *ms >= 50.0 && *ms <= 55.0,
            "PWM off {ms} ms after the last command"
        );
    }
    signal(&emu.child, "-INT");
    let rest = emu.rest(Duration::from_secs(3));
    for n in 1..=3 {
        let l = rest
            .iter()
            .find(|l| l.starts_with(&format!("node {n}: ")))
            .unwrap_or_else(|| panic!("final state of node {n}: {rest:#?}"));
        assert!(
            l.contains("Fault") && l.contains("FAULT_WATCHDOG") && l.contains("duty [0, 0]"),
            "{l}"
        );
        assert!(l.contains("watchdog 1"), "{l}");
    }
}

/// Ctrl-C (SIGINT) on the host: every node disabled, exit code 4.
#[test]
fn ctrl_c_disables_every_node() {
    if skip_in_debug("ctrl_c_disables_every_node") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    with_running_loop("ctrl_c_disables_every_node", || {
        let emu = mcu_sim(&[]);
        let csv = tmp("ctrl_c.csv");
        let h = host(&emu.path, &["--duration", "10"], &csv);
        emu.wait_for(Duration::from_secs(10), |l| l.contains("node 3: enabled"));
        thread::sleep(Duration::from_millis(500));
        let h = still_running(h)?;
        signal(&h, "-INT");
        let (code, err) = finish(h, Duration::from_secs(10));
        eprintln!("{err}");
        if code != 4 && !err.contains("interrupted") {
            if let Some(why) = stopped_by_itself(&err) {
                return Err(why);
            }
        }
        assert_eq!(code, 4, "{err}");
        assert!(err.contains("interrupted"), "{err}");
        assert!(
            err.contains("acknowledged by nodes [1, 2, 3]"),
            "every node disabled: {err}"
        );
        for n in 1..=3 {
            emu.wait_for(Duration::from_secs(3), |l| {
                l.contains(&format!("node {n}: disabled"))
            });
        }
        Ok(())
    });
}

/// A node that never answers: start-up fails, exit code 3, nothing enabled.
#[test]
fn node_that_never_answers() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let emu = mcu_sim(&["--absent", "2"]);
    let csv = tmp("absent.csv");
    let h = host(&emu.path, &["--duration", "1"], &csv);
    let (code, err) = finish(h, Duration::from_secs(10));
    eprintln!("{err}");
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("node 2 does not answer Ping"), "{err}");
    let seen = emu.rest(Duration::from_millis(300));
    assert!(!seen.iter().any(|l| l.contains("enabled")), "{seen:#?}");
}

/// A port that does not exist: exit code 3 and the OS's reason.
#[test]
fn missing_port() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let h = host("/dev/does-not-exist-anat", &[], &tmp("none.csv"));
    let (code, err) = finish(h, Duration::from_secs(10));
    assert_eq!(code, 3, "{err}");
    assert!(
        err.contains("cannot open /dev/does-not-exist-anat"),
        "{err}"
    );
}

/// A short run that completes: exit code 0, every node disabled.
#[test]
fn short_run_completes() {
    if skip_in_debug("short_run_completes") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let emu = mcu_sim(&[]);
    let csv = tmp("complete.csv");
    let h = host(&emu.path, &["--duration", "0.3"], &csv);
    let (code, err) = finish(h, Duration::from_secs(20));
    eprintln!("{err}");
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("run completed"), "{err}");
    assert!(err.contains("acknowledged by nodes [1, 2, 3]"), "{err}");
    // 0.3 s at 1 kHz: cycles 0..=300, each run (one telemetry row) or
    // skipped as a missed deadline.
    let rows = std::fs::read_to_string(&csv).unwrap().lines().count() - 1;
    let cycles = number_after(&err, "cycles ").expect("cycles");
    let missed = number_after(&err, "deadline misses ").expect("deadline misses");
    assert_eq!(rows as u64, cycles, "one telemetry row per cycle run");
    assert_eq!(cycles + missed, 301, "{err}");
}

/// Bad options: exit code 2 before any port is opened.
#[test]
fn bad_options_exit_2() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let h = host(
        "/dev/does-not-exist-anat",
        &["--nodes", "7"],
        &tmp("bad.csv"),
    );
    let (code, err) = finish(h, Duration::from_secs(10));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--nodes 7 cannot drive 5 joints"), "{err}");
    // The plant's clock above the wall clock's, stopped, or not a number.
    for s in ["0", "1.5", "inf", "NaN"] {
        let h = host(
            "/dev/does-not-exist-anat",
            &[&format!("--sim-speed={s}")],
            &tmp("bad.csv"),
        );
        let (code, err) = finish(h, Duration::from_secs(10));
        assert_eq!(code, 2, "--sim-speed {s}: {err}");
        assert!(
            err.contains("must be > 0 and <= 1") && !err.contains("cannot open"),
            "--sim-speed {s}: {err}"
        );
    }
}

/// A telemetry file that cannot be created: exit code 1 before any port is opened.
#[test]
fn telemetry_not_writable_exit_1() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let csv = std::path::Path::new("/dev/null/anat/run.csv");
    let h = host("/dev/does-not-exist-anat", &[], csv);
    let (code, err) = finish(h, Duration::from_secs(10));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("cannot create /dev/null/anat"), "{err}");
}

/// The loop holds with default options (no `--rt`): consecutive runs against
/// `anat mcu-sim` complete, each from a fresh emulator (a stopped arm sags
/// once disabled, so it is no longer at the rest posture). The README's
/// 20 runs of 10 s, shortened to 3 of 2 s.
/// Two busy loops in other processes (one per core), stopped on drop.
struct BusyLoops(Vec<Child>);

impl BusyLoops {
    fn start() -> BusyLoops {
        BusyLoops(
            (0..2)
                .map(|_| {
                    Command::new("sh")
                        .args(["-c", "while :; do :; done"])
                        .spawn()
                        .expect("spawn a busy loop")
                })
                .collect(),
        )
    }
}

impl Drop for BusyLoops {
    fn drop(&mut self) {
        for c in &mut self.0 {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The shortened soak (`scripts/pty_soak.sh 20 [--load]` is the full one):
/// consecutive 2 s runs with default options (no `--rt`), a fresh emulator each.
fn consecutive_runs(name: &str) {
    let mut failed = Vec::new();
    for i in 0..3 {
        let emu = spawn_mcu_sim(&[]);
        let csv = tmp(&format!("{name}{i}.csv"));
        let h = Command::new(BIN)
            .args(["run", "--port", &emu.path, "--duration", "2", "--telemetry"])
            .arg(&csv)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("spawn anat run");
        let (code, err) = finish(h, Duration::from_secs(30));
        eprintln!("{name} run {}: exit {code}\n{err}", i + 1);
        if code != 0 {
            failed.push((i + 1, code, err));
        }
    }
    assert!(failed.is_empty(), "runs that did not complete: {failed:#?}");
}

/// Issue 12's second Verify item, shortened: both cores kept busy by other
/// processes at the same priority, default options.
#[test]
fn consecutive_default_runs_complete_under_load() {
    if skip_in_debug("consecutive_default_runs_complete_under_load") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let _busy = BusyLoops::start();
    consecutive_runs("loaded");
}

#[test]
fn consecutive_default_runs_complete() {
    if skip_in_debug("consecutive_default_runs_complete") {
        return;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    consecutive_runs("consecutive");
}
