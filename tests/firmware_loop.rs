//! `anat run --port` through the real node firmware: `firmware/build/anat_sim
//! --plant anat --joints 5` runs the ATmega16 ELF on three simulated chips on
//! one RS-485 bus, around the plant `anat mcu-sim` uses (anat_hw::plant,
//! linked in through crates/anat-plant-ffi). Each law runs two laps of the
//! rectangle at 1 kHz with protocol version 2's group exchange (`anat run`'s
//! default), and is compared with the pure simulation of the same experiment
//! (`anat simulate`); the simulator's own checks (the firmware's encoder
//! counts against the plant, collisions on the bus, its lag behind the wall
//! clock) are read from its report.
//!
//! Every run through the firmware is a lockstep co-simulation: the host runs
//! on the simulator's clock (`anat_sim --lockstep FILE`, `anat run --lockstep
//! FILE`; crates/anat-hw/src/lockstep.rs, docs/protocol.md §7), so the
//! firmware, the bus and the law are cycle-exact in simulated time however
//! loaded or virtualised the machine is (on a 2-vCPU VM whose vCPUs were held
//! back for up to 20 ms, the wall-clock co-simulation lost thousands of
//! replies). The host loop's own 1 kHz timing in real time is tested against
//! `anat mcu-sim` (tests/hw_loop.rs).
//!
//! Needs the AVR toolchain and simavr: `make -C firmware check` builds the
//! firmware and the simulator, then runs these tests with
//! `cargo test --release --test firmware_loop -- --ignored`; a plain `cargo
//! test` lists them as ignored. Both processes run with `--rt` (SCHED_FIFO
//! when permitted), as in tests/hw_loop.rs.
#![allow(clippy::unwrap_used, clippy::expect_used, clippy::panic)]

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc::channel;
use std::sync::Mutex;
use std::thread;
use std::time::{Duration, Instant};

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

const BIN: &str = env!("CARGO_BIN_EXE_anat");

/// Protocol version 2's group exchange at 1 kHz (docs/protocol.md §7), two
/// laps of the rectangle: the bar for the hardware path.
const CONTROL_DT: &str = "0.001";
const LAPS: &str = "2";
/// Workspace RMS through the firmware against the pure simulation of the
/// same law at the same rate (`anat simulate`, measured 0.125 / 0.122 mm).
const RMS_RATIO_BOUND: f64 = 1.2;
/// Deadline misses, as a fraction of the cycles.
const MISS_BOUND: f64 = 0.005;
/// The firmware's encoder count against the plant's true position, every joint.
const COUNT_BOUND: i64 = 1;
/// Version 1's exchange (`--per-node`) on the shared bus: the rate that holds
/// through the firmware today. Each node's exchange (request, State
/// reply, the pty's turnaround) takes ~0.65 ms on the simulated line, three
/// of them fit 2.5 ms (README, "Known limits").
const RATE: &str = "400";
/// The control period of [`RATE`] [s], as `anat run --control-dt` takes it.
const CONTROL_DT_400: &str = "0.0025";
/// Stated in the README: workspace RMS and max error through the firmware.
const WS_RMS_BOUND: f64 = 0.020;
const WS_MAX_BOUND: f64 = 0.030;
/// The firmware's lift count against the plant (1 count = 1 µm), every State
/// against the plant at the instant the node latched its LS7366R counters
/// (the former ×2 interrupt decoder miscounted above ~0.029 m/s: 722–762
/// counts off here; firmware/README.md).
const LIFT_COUNT_BOUND: i64 = COUNT_BOUND;
/// The revolute joints move slowly enough never to miscount.
const REVOLUTE_COUNT_BOUND: i64 = 0;

fn firmware_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("firmware")
}

fn need(path: &Path) -> &Path {
    assert!(
        path.exists(),
        "{} is missing: build it with `make -C firmware firmware sim` \
         (`make -C firmware check` runs these tests)",
        path.display()
    );
    path
}

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("anat-fw-loop-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

/// A running simulator that printed `pty: PATH`.
struct Nodes {
    child: Child,
    path: String,
    stderr: PathBuf,
    /// The simulator's lockstep clock file, for `anat run --lockstep`.
    clock: PathBuf,
}

impl Drop for Nodes {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn(mut cmd: Command, stderr: PathBuf, clock: PathBuf) -> Nodes {
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .expect("spawn the nodes");
    let out = child.stdout.take().unwrap();
    let (tx, rx) = channel();
    thread::spawn(move || {
        let mut lines = BufReader::new(out).lines();
        if let Some(Ok(l)) = lines.next() {
            let _ = tx.send(l);
        }
        for _ in lines {}
    });
    let first = rx
        .recv_timeout(Duration::from_secs(10))
        .expect("the nodes print their pty first");
    let path = first
        .strip_prefix("pty: ")
        .unwrap_or_else(|| panic!("first line is `pty: PATH`, got {first:?}"))
        .to_string();
    Nodes {
        child,
        path,
        stderr,
        clock,
    }
}

/// The simulator, in lockstep with the host (module docs).
fn firmware_nodes(tag: &str) -> Nodes {
    let dir = firmware_dir();
    let sim = need(&dir.join("build/anat_sim")).to_path_buf();
    let elf = need(&dir.join("build/anat_node.elf")).to_path_buf();
    let clock = tmp(&format!("{tag}.clock"));
    let mut cmd = Command::new(sim);
    cmd.current_dir(&dir)
        .args(["--plant", "anat", "--joints", "5", "--lockstep"])
        .arg(&clock)
        .arg("--elf")
        .arg(elf);
    spawn(cmd, tmp(&format!("{tag}.sim.err")), clock)
}

/// SIGINT, wait, and the report on stderr.
fn stop(mut nodes: Nodes) -> String {
    let _ = Command::new("kill")
        .args(["-INT", &nodes.child.id().to_string()])
        .status();
    let end = Instant::now() + Duration::from_secs(10);
    while nodes.child.try_wait().unwrap().is_none() {
        assert!(Instant::now() < end, "the nodes did not stop on SIGINT");
        thread::sleep(Duration::from_millis(20));
    }
    std::fs::read_to_string(&nodes.stderr).unwrap()
}

/// `anat run` against `nodes` to the end, on the simulator's clock: exit
/// code, stderr, wall time.
fn host(nodes: &Nodes, extra: &[&str], csv: &Path) -> (i32, String, Duration) {
    let t0 = Instant::now();
    let mut cmd = Command::new(BIN);
    cmd.args(["run", "--port", &nodes.path, "--telemetry"])
        .arg(csv)
        .arg("--lockstep")
        .arg(&nodes.clock);
    let out = cmd
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .output()
        .expect("run anat run");
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    (out.status.code().unwrap_or(-1), err, t0.elapsed())
}

/// Workspace tracking from a telemetry CSV (tool position from the measured
/// joints against the desired one), over every row.
#[derive(Debug)]
struct Tracking {
    cycles: usize,
    rms: f64,
    max: f64,
    lost: u64,
    last_cycle: u64,
}

fn tracking(csv: &Path) -> Tracking {
    let text = std::fs::read_to_string(csv).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| {
        head.iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no column {name} in {head:?}"))
    };
    let x = [col("x_m"), col("y_m"), col("z_m")];
    let xd = [col("x_d_m"), col("y_d_m"), col("z_d_m")];
    let (lost, cycle) = (col("lost"), col("cycle"));
    let mut t = Tracking {
        cycles: 0,
        rms: 0.0,
        max: 0.0,
        lost: 0,
        last_cycle: 0,
    };
    for l in lines {
        let v: Vec<&str> = l.split(',').collect();
        let f = |i: usize| v[i].parse::<f64>().unwrap();
        let e2: f64 = (0..3).map(|a| (f(x[a]) - f(xd[a])).powi(2)).sum();
        t.rms += e2;
        t.max = t.max.max(e2.sqrt());
        t.lost += v[lost].parse::<u64>().unwrap();
        t.last_cycle = v[cycle].parse().unwrap();
        t.cycles += 1;
    }
    assert!(t.cycles > 0, "{} has no rows", csv.display());
    t.rms = (t.rms / t.cycles as f64).sqrt();
    t
}

/// The number after `key` on the first line of `s` that contains `line_key`.
fn number(s: &str, line_key: &str, key: &str) -> Option<f64> {
    let line = s.lines().find(|l| l.contains(line_key))?;
    let at = line.find(key)? + key.len();
    let num: String = line[at..]
        .chars()
        .take_while(|c| c.is_ascii_digit() || *c == '.' || *c == '-')
        .collect();
    num.parse().ok()
}

/// The pure simulation's workspace RMS [m] of each law (`anat simulate`, the
/// same experiment: 2 laps, 1 kHz), the independent reference.
fn pure_simulation_rms(laws: &[&str], laps: &str, control_dt: &str) -> Vec<f64> {
    let dir = tmp(&format!("puresim-{control_dt}"));
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args(["simulate", "--controller", &laws.join(","), "--laps", laps])
        .args(["--control-dt", control_dt, "--no-plot"])
        .output()
        .expect("run anat simulate");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(dir.join("out/summary.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (name, rms) = (
        head.iter().position(|h| *h == "controller").unwrap(),
        head.iter().position(|h| *h == "ws_rms_m").unwrap(),
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    laws.iter()
        .map(|law| {
            let row = rows.iter().find(|r| r[name] == *law).unwrap();
            row[rms].parse().unwrap()
        })
        .collect()
}

/// Version 1's exchange (run by `make -C firmware check`): one lap of the
/// rectangle, hierarchical law, at 400 Hz through the firmware on the shared
/// bus, one request at a time (in lockstep), against the pure simulation of
/// the same experiment at the same rate (`anat simulate --control-dt
/// 0.0025`): within [`RMS_RATIO_BOUND`].
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn firmware_v1_exchange_at_400hz() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let t_all = Instant::now();
    let args = [
        "--home-at-rest",
        "--shared-bus",
        // Protocol version 2 at 2 Mbaud, the exchange of version 1 (one
        // request in flight); the group exchange at 1 kHz is
        // `firmware_holds_1khz_like_the_simulation` below.
        "--per-node",
        "--control-dt",
        CONTROL_DT_400,
    ];
    let pure = pure_simulation_rms(&["hierarchical"], "1", CONTROL_DT_400)[0];
    let fw = firmware_nodes("fw");
    let fw_csv = tmp("fw.csv");
    let (code, fw_err, fw_wall) = host(&fw, &args, &fw_csv);
    let sim_report = stop(fw);
    eprintln!("--- anat run through the firmware ({fw_wall:.2?}):\n{fw_err}");
    eprintln!("--- anat_sim:\n{sim_report}");
    assert_eq!(code, 0, "through the firmware: {fw_err}");
    assert!(
        fw_err.contains("homing (--home-at-rest): counts read at start-up"),
        "{fw_err}"
    );
    let f = tracking(&fw_csv);
    let period = 1.0 / RATE.parse::<f64>().unwrap();
    let expected = (8.0 / period) as u64 + 1;
    eprintln!(
        "workspace error, 1 lap at {RATE} Hz: firmware RMS {:.3} mm max {:.3} mm ({} cycles, \
         {} lost), pure simulation RMS {:.3} mm: ratio {:.3}; test wall time {:.1?}",
        f.rms * 1e3,
        f.max * 1e3,
        f.cycles,
        f.lost,
        pure * 1e3,
        f.rms / pure,
        t_all.elapsed()
    );
    assert_eq!(f.last_cycle + 1, expected, "ran to the end: {f:?}");
    assert_eq!(f.cycles as u64, expected, "no missed deadline: {f:?}");
    assert_eq!(f.lost, 0, "no lost reply: {f:?}");
    assert!(f.rms <= WS_RMS_BOUND, "firmware RMS {} m", f.rms);
    assert!(f.max <= WS_MAX_BOUND, "firmware max {} m", f.max);
    assert!(
        f.rms <= RMS_RATIO_BOUND * pure,
        "firmware {} m vs pure simulation {} m",
        f.rms,
        pure
    );

    // The simulator's checks: every encoder count against the plant, the bus.
    for j in 0..5 {
        let key = format!("joint {j} (node");
        let diff = number(&sim_report, &key, "max |difference| ")
            .unwrap_or_else(|| panic!("no encoder check for joint {j}")) as i64;
        // States checked (the LS7366R firmware: every State of the run)
        if let Some(checked) = number(&sim_report, &key, "LS7366R: ") {
            assert!(
                checked >= (f.cycles / 2) as f64,
                "joint {j}: {checked} States checked in {} cycles",
                f.cycles
            );
        }
        let bound = if j == 0 {
            LIFT_COUNT_BOUND
        } else {
            REVOLUTE_COUNT_BOUND
        };
        assert!(
            diff <= bound,
            "joint {j}: the firmware's count is {diff} off the plant's"
        );
    }
    // Polling keeps the replies apart.
    let collisions = number(&sim_report, "bus: ", "bus: ").expect("bus report");
    assert_eq!(collisions, 0.0, "collisions on the bus");
}

/// One run of `law` at 1 kHz through the firmware (protocol version 2's group
/// exchange on the shared bus, in lockstep), and what the host and the
/// simulator report of it.
struct Run1k {
    law: &'static str,
    code: i32,
    err: String,
    group: bool,
    t: Tracking,
    expected: u64,
    misses: f64,
    lost: f64,
    collisions: f64,
    slot_misses: f64,
    overruns: f64,
    /// Largest encoder count off the plant's, over the joints.
    count_diff: i64,
    /// Largest State timestamp step off its latch instants' step [µs].
    ts_err: f64,
    /// States whose timestamp step is more than 8 µs off, and all States.
    ts_bad: f64,
    states: f64,
    /// The simulator's lockstep and slot-miss summary, for every message.
    sim: String,
}

fn run_1khz(law: &'static str, laps: &str) -> Run1k {
    // A fresh simulator per run: the arm starts at rest.
    let fw = firmware_nodes(law);
    let csv = tmp(&format!("{law}.csv"));
    let args = [
        "--home-at-rest",
        "--shared-bus",
        "--control-dt",
        CONTROL_DT,
        "--laps",
        laps,
        "-c",
        law,
    ];
    let (code, err, wall) = host(&fw, &args, &csv);
    let sim = stop(fw);
    eprintln!("--- {law}: anat run through the firmware ({wall:.2?}):\n{err}");
    eprintln!("--- anat_sim:\n{sim}");
    let sum = |key: &str| -> f64 {
        sim.lines()
            .filter(|l| l.contains(key))
            .filter_map(|l| number(l, "(addr ", "): "))
            .sum()
    };
    let slot_misses = sum("not complete at the node's slot");
    let overruns = sum("receive overrun(s)");
    let summary = format!(
        "{}; {slot_misses} group replies not complete at their slot",
        sim.lines()
            .find(|l| l.contains("lockstep:"))
            .unwrap_or("the simulator reports no lockstep")
            .trim_start_matches("anat_sim: ")
    );
    let count_diff = (0..5)
        .map(|j| {
            number(&sim, &format!("joint {j} (node"), "max |difference| ")
                .unwrap_or_else(|| panic!("no encoder check for joint {j}")) as i64
        })
        .max()
        .unwrap();
    let ts_lines = || sim.lines().filter(|l| l.contains("State timestamps"));
    let ts_err = ts_lines()
        .filter_map(|l| number(l, "latch instants ", "latch instants "))
        .fold(0.0, f64::max);
    let ts_bad: f64 = ts_lines()
        .filter_map(|l| number(l, " States (", " States ("))
        .sum();
    let states: f64 = ts_lines()
        .filter_map(|l| number(l, " us over ", " us over "))
        .sum();
    let laps_n: f64 = laps.parse().unwrap();
    Run1k {
        law,
        code,
        group: err.contains("group exchange (SyncDuty)") && err.contains("lockstep"),
        t: tracking(&csv),
        expected: (8.0 * laps_n / CONTROL_DT.parse::<f64>().unwrap()) as u64 + 1,
        misses: number(&err, "deadline misses ", "deadline misses ").unwrap_or(f64::NAN),
        lost: number(&err, "timeouts ", "lost ").unwrap_or(f64::NAN),
        collisions: number(&sim, "bus: ", "bus: ").expect("bus report"),
        slot_misses,
        overruns,
        count_diff,
        ts_err,
        ts_bad,
        states,
        sim: summary,
        err,
    }
}

/// The bar (issue 12, Verify; run by `make -C firmware check`, so by
/// the test command and CI): each law for two laps of the rectangle at 1 kHz
/// through the firmware on the shared bus with protocol version 2's group
/// exchange, in lockstep: the run completes, 0 bus collisions, ≤ 0.5 %
/// deadline misses, ≤ 0.5 % of the replies not ready at their slot, 0 lost
/// replies, every encoder count within 1 count of the plant, the timestamps
/// of all but 0.1 % of the States on their latch instants (within 8 µs: two
/// 4 µs ticks), and the workspace RMS within [`RMS_RATIO_BOUND`] of the pure
/// simulation of the same law (`anat simulate`).
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn firmware_holds_1khz_like_the_simulation() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let laws = ["hierarchical", "hierarchical_robust"];
    let pure = pure_simulation_rms(&laws, LAPS, CONTROL_DT);
    let mut failures = Vec::new();
    for (law, pure_rms) in laws.into_iter().zip(pure) {
        let r = run_1khz(law, LAPS);
        eprintln!(
            "{}: at 1 kHz through the firmware: workspace RMS {:.3} mm max {:.3} mm, pure \
             simulation {:.3} mm (ratio {:.3}); {} cycles, {} deadline misses, {} lost, {} \
             collisions, {} receive overruns, counts within {}, timestamps within {:.1} us ({} of \
             {} States more than 8 us off); {}",
            r.law,
            r.t.rms * 1e3,
            r.t.max * 1e3,
            pure_rms * 1e3,
            r.t.rms / pure_rms,
            r.t.cycles,
            r.misses,
            r.lost,
            r.collisions,
            r.overruns,
            r.count_diff,
            r.ts_err,
            r.ts_bad,
            r.states,
            r.sim
        );
        let mut fail = |ok: bool, what: String| {
            if !ok {
                failures.push(format!("{law}: {what} ({})", r.sim));
            }
        };
        fail(
            r.code == 0,
            format!("exit code {}: {}", r.code, first_error(&r.err)),
        );
        fail(r.group, "not version 2's exchange in lockstep".into());
        fail(
            r.t.last_cycle + 1 == r.expected,
            format!("ran to cycle {} of {}", r.t.last_cycle + 1, r.expected),
        );
        let n = r.expected as f64;
        fail(
            r.misses <= MISS_BOUND * n,
            format!("{} deadline misses in {} cycles", r.misses, r.expected),
        );
        fail(
            r.slot_misses <= MISS_BOUND * n,
            format!("{} replies not ready at their slot", r.slot_misses),
        );
        fail(r.lost == 0.0, format!("{} lost replies", r.lost));
        fail(
            r.t.lost == 0,
            format!("{} lost replies in the telemetry", r.t.lost),
        );
        fail(
            r.collisions == 0.0,
            format!("{} bus collisions", r.collisions),
        );
        fail(
            r.count_diff <= COUNT_BOUND,
            format!("a count {} off the plant's", r.count_diff),
        );
        fail(
            r.ts_err <= 8.0 || r.ts_bad <= 0.001 * r.states,
            format!(
                "{} of {} State timestamps more than 8 us off their latch (largest {} us)",
                r.ts_bad, r.states, r.ts_err
            ),
        );
        fail(
            r.t.rms <= RMS_RATIO_BOUND * pure_rms,
            format!(
                "workspace RMS {} m, pure simulation {} m",
                r.t.rms, pure_rms
            ),
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The first `error:` line of `anat run`'s report (or all of it).
fn first_error(err: &str) -> &str {
    err.lines().find(|l| l.starts_with("error:")).unwrap_or(err)
}

/// Without `--home-at-rest` the encoders' boot count 0 is not the rest
/// posture: `anat run` refuses to start (exit 3) and says what to do.
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn firmware_unhomed_start_is_refused() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let fw = firmware_nodes("unhomed");
    let (code, err, _) = host(&fw, &["--shared-bus"], &tmp("unhomed.csv"));
    let report = stop(fw);
    eprintln!("{err}");
    assert_eq!(code, 3, "{err}");
    assert!(err.contains("are the encoders homed?"), "{err}");
    assert!(
        err.contains("hint: the arm is not at the rest posture"),
        "{err}"
    );
    assert!(
        err.contains("--home-at-rest takes the present counts"),
        "{err}"
    );
    assert!(err.contains("acknowledged by nodes [1, 2, 3]"), "{err}");
    assert!(!err.contains("homing (--home-at-rest)"), "{err}");
    assert!(report.contains("plant anat:"), "{report}");
}

/// Bad options of the simulator: a clear message and exit code 2, no pty.
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn simulator_rejects_bad_plant_options() {
    let dir = firmware_dir();
    let sim = need(&dir.join("build/anat_sim")).to_path_buf();
    for (args, says) in [
        (
            &["--plant", "anat", "--joints", "3"][..],
            "--plant anat is the 5-joint ANAT arm",
        ),
        (&["--plant", "arm"][..], "--plant arm: unknown plant"),
        (
            &["--plant", "anat", "--joints", "5", "--preset", "wild"][..],
            "--preset wild: unknown preset",
        ),
        (
            &["--plant", "anat", "--joints", "5", "--seed", "x1"][..],
            "--seed x1 is not a number",
        ),
    ] {
        let out = Command::new(&sim)
            .current_dir(&dir)
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
        assert!(out.stdout.is_empty(), "{args:?}: no pty");
    }
}
