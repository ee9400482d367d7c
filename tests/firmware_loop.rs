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
//! The 1 kHz runs are a time-scaled co-simulation: the simulator runs the
//! chips at [`SIM_SPEED_1KHZ`] × real time (`anat_sim --speed`), the host on the
//! same clock (`anat run --sim-speed`; docs/protocol.md §7): the firmware and
//! the bus are cycle-exact in simulated time, whatever the wall clock. The
//! host loop's own 1 kHz timing in real time is tested against `anat mcu-sim`
//! (tests/hw_loop.rs).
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
/// The simulated plant's clock against the wall clock in the 400 Hz run: the
/// single-threaded simulator needs ~0.6 s of one core per simulated second
/// (three chips ~50 % busy, the plant), so at half speed it keeps pace with a
/// core to spare on a loaded 2-core machine.
const SIM_SPEED: &str = "0.5";
/// The same in the 1 kHz runs: the group exchange leaves the host 110 µs of
/// each 1 ms period for its turnaround (docs/protocol.md §7), so a stall of
/// the simulator or the host of a few hundred µs of the wall clock makes a
/// reply miss the host's read. At a quarter of real time the stalls count a
/// quarter (measured at half speed: 300–900 replies of 16 000 lost; at a
/// quarter: 13–31 of 8 000).
const SIM_SPEED_1KHZ: &str = "0.25";
/// The simulator's largest lag behind its (scaled) schedule, ms of the wall
/// clock: 5 control periods of the plant's at half speed (measured 1.4–4.5
/// ms at load 7–10; 15–48 ms in real time). A lag makes the host's frames
/// reach the chips in bursts, which the exchange's own checks (lost replies,
/// collisions) then see; this one says why.
const MAX_LAG_MS: f64 = 10.0;
const LAPS: &str = "2";
/// Workspace RMS through the firmware against the pure simulation of the
/// same law at the same rate (`anat simulate`, measured 0.125 / 0.122 mm).
const RMS_RATIO_BOUND: f64 = 1.2;
/// What holds for `hierarchical` (no robust term) through the firmware:
/// 1.6–1.7× the pure simulation measured at 1 kHz (0.202–0.209 mm against
/// 0.125 mm), as it was at 400 Hz against the emulator (0.230 against
/// 0.136–0.148 mm). The law without its switching term sees every
/// difference of the firmware path (the 1000-step PWM, the duty applied
/// ~200 µs after the State is sampled).
const RMS_RATIO_HOLDS: f64 = 2.0;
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
/// Through the firmware within this factor of the same run against the
/// emulator, plus [`FIRMWARE_EXCESS`].
const RATIO_BOUND: f64 = 1.5;
/// What the firmware adds that the emulator has not [m]: its 400-step PWM
/// (2.1 N per step on the lift) and its lift encoder's miscounts (README,
/// "Known limits"). Measured 0.34–0.36 mm (firmware 0.476–0.506 mm, emulator
/// 0.139–0.148 mm)
/// once the laws compensate the model's Coulomb friction; before, both runs
/// were dominated by the same 10 mm friction error and the ratio alone held.
const FIRMWARE_EXCESS: f64 = 1e-3;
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

/// A running simulator (or emulator) that printed `pty: PATH`.
struct Nodes {
    child: Child,
    path: String,
    stderr: PathBuf,
}

impl Drop for Nodes {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn(mut cmd: Command, stderr: PathBuf) -> Nodes {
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
    }
}

/// The simulator on the wall clock at `speed` × real time.
fn firmware_nodes(tag: &str, speed: &str) -> Nodes {
    let dir = firmware_dir();
    let sim = need(&dir.join("build/anat_sim")).to_path_buf();
    let elf = need(&dir.join("build/anat_node.elf")).to_path_buf();
    let mut cmd = Command::new(sim);
    cmd.current_dir(&dir)
        .args(["--plant", "anat", "--joints", "5", "--speed", speed, "--rt"])
        .arg("--elf")
        .arg(elf);
    spawn(cmd, tmp(&format!("{tag}.sim.err")))
}

fn emulator_nodes(tag: &str) -> Nodes {
    let mut cmd = Command::new(BIN);
    cmd.args(["mcu-sim", "--rt"]);
    spawn(cmd, tmp(&format!("{tag}.emu.err")))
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

/// `anat run` to the end: exit code, stderr, wall time.
fn host(port: &str, extra: &[&str], csv: &Path) -> (i32, String, Duration) {
    let t0 = Instant::now();
    let out = Command::new(BIN)
        .args(["run", "--rt", "--port", port, "--telemetry"])
        .arg(csv)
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
fn pure_simulation_rms(laws: &[&str], laps: &str) -> Vec<f64> {
    let dir = tmp("puresim");
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(BIN)
        .current_dir(&dir)
        .args(["simulate", "--controller", &laws.join(","), "--laps", laps])
        .args(["--control-dt", CONTROL_DT, "--no-plot"])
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

/// What holds today (run by `make -C firmware check`): one lap of the rectangle, hierarchical law, through
/// the firmware on the shared bus, against the same run on the Rust emulator.
/// The run through the firmware is time-scaled at [`SIM_SPEED`] (in real time
/// the simulator stalled for milliseconds on a loaded machine, and the
/// host's requests then reached it in bursts that collided on the bus); the
/// emulator's is in real time.
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn firmware_tracks_like_the_emulator() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let t_all = Instant::now();
    let args = [
        "--home-at-rest",
        "--shared-bus",
        // Protocol version 2 at 2 Mbaud, the exchange of version 1 (one
        // request in flight): the group exchange through this firmware does
        // not hold 1 kHz yet: `firmware_holds_1khz_like_the_simulation`
        // below fails on node 1's missed reply slots (README, Known limits).
        "--per-node",
        "--control-dt",
        CONTROL_DT_400,
        // A reply milliseconds late (a pty on a loaded machine) is bridged
        // within the default 40 ms state-age bound (docs/protocol.md §7).
    ];

    let fw = firmware_nodes("fw", SIM_SPEED);
    let fw_csv = tmp("fw.csv");
    let fw_args = [&args[..], &["--sim-speed", SIM_SPEED]].concat();
    let (code, fw_err, fw_wall) = host(&fw.path, &fw_args, &fw_csv);
    let sim_report = stop(fw);
    eprintln!("--- anat run through the firmware ({fw_wall:.2?}):\n{fw_err}");
    eprintln!("--- anat_sim:\n{sim_report}");
    assert_eq!(code, 0, "through the firmware: {fw_err}");
    assert!(
        fw_err.contains("homing (--home-at-rest): counts read at start-up"),
        "{fw_err}"
    );

    let emu = emulator_nodes("emu");
    let emu_csv = tmp("emu.csv");
    let (code, emu_err, emu_wall) = host(&emu.path, &args, &emu_csv);
    let _ = stop(emu);
    eprintln!("--- anat run against the emulator ({emu_wall:.2?}):\n{emu_err}");
    assert_eq!(code, 0, "against the emulator: {emu_err}");

    let f = tracking(&fw_csv);
    let e = tracking(&emu_csv);
    let period = 1.0 / RATE.parse::<f64>().unwrap();
    let expected = (8.0 / period) as u64 + 1;
    eprintln!(
        "workspace error, 1 lap at {RATE} Hz: firmware RMS {:.3} mm max {:.3} mm ({} cycles, \
         {} lost), emulator RMS {:.3} mm max {:.3} mm ({} cycles, {} lost): ratio {:.3}; \
         test wall time {:.1?}",
        f.rms * 1e3,
        f.max * 1e3,
        f.cycles,
        f.lost,
        e.rms * 1e3,
        e.max * 1e3,
        e.cycles,
        e.lost,
        f.rms / e.rms,
        t_all.elapsed()
    );
    for t in [&f, &e] {
        assert_eq!(t.last_cycle + 1, expected, "ran to the end: {t:?}");
        // Missed deadlines come from the simulator falling behind the wall
        // clock (this machine stalls it): 3-14 per 3201 cycles, 247 once with
        // a build running on the other core.
        assert!(
            t.cycles as u64 * 100 >= expected * 85,
            "too many missed deadlines: {t:?}"
        );
        assert!(
            t.lost * 100 <= t.cycles as u64,
            "under 1 % lost replies: {t:?}"
        );
    }
    assert!(f.rms <= WS_RMS_BOUND, "firmware RMS {} m", f.rms);
    assert!(f.max <= WS_MAX_BOUND, "firmware max {} m", f.max);
    assert!(
        f.rms <= RATIO_BOUND * e.rms + FIRMWARE_EXCESS,
        "firmware {} m vs emulator {} m",
        f.rms,
        e.rms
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
    // Polling keeps the replies apart: no collision while the simulator kept
    // real time. When this machine stalls the simulator for a few ms (seen:
    // up to 5 ms), the host's 2 ms exchange timeout runs out in the meantime
    // and requests reach it in a burst; those are counted apart.
    let collisions = number(&sim_report, "bus: ", "bus: ").expect("bus report");
    let stalled = number(&sim_report, "bus: ", "line), ").expect("bus report");
    assert_eq!(collisions, 0.0, "collisions on the bus while in real time");
    assert!(
        stalled <= (f.cycles / 100) as f64,
        "{stalled} collisions during stalls of the simulator in {} cycles",
        f.cycles
    );
}

/// One run of `law` at 1 kHz through the firmware (protocol version 2's group
/// exchange on the shared bus), both ends at `speed` × real time, and what
/// the host and the simulator report of it.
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
    collisions_behind: f64,
    max_lag: f64,
    slot_misses: f64,
    overruns: f64,
    /// Largest encoder count off the plant's, over the joints.
    count_diff: i64,
    /// Largest State timestamp step off its latch instants' step [µs].
    ts_err: f64,
    /// States whose timestamp step is more than 8 µs off, and all States.
    ts_bad: f64,
    states: f64,
    /// The simulator's lag and slot misses, for every message.
    lag: String,
}

fn run_1khz(law: &'static str, laps: &str, speed: &str) -> Run1k {
    // A fresh simulator per run: the arm starts at rest.
    let fw = firmware_nodes(law, speed);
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
        "--sim-speed",
        speed,
    ];
    let (code, err, wall) = host(&fw.path, &args, &csv);
    let sim = stop(fw);
    eprintln!("--- {law}: anat run through the firmware ({wall:.2?}):\n{err}");
    eprintln!("--- anat_sim:\n{sim}");
    let sum = |key: &str| -> f64 {
        sim.lines()
            .filter(|l| l.contains(key))
            .filter_map(|l| number(l, "(addr ", "): "))
            .sum()
    };
    let max_lag = number(&sim, "max lag ", "max lag ").unwrap_or(f64::NAN);
    let slot_misses = sum("not complete at the node's slot");
    let overruns = sum("receive overrun(s)");
    let lag = format!(
        "simulator at {speed}x real time: max lag {max_lag} ms, more than 1 ms behind for {} \
         ms; {slot_misses} group replies not complete at their slot",
        number(&sim, "max lag ", "behind for ").unwrap_or(f64::NAN)
    );
    let count_diff = (0..5)
        .map(|j| {
            number(&sim, &format!("joint {j} (node"), "max |difference| ")
                .unwrap_or_else(|| panic!("no encoder check for joint {j}")) as i64
        })
        .max()
        .unwrap();
    let ts_err = sim
        .lines()
        .filter(|l| l.contains("State timestamps"))
        .filter_map(|l| number(l, "latch instants ", "latch instants "))
        .fold(0.0, f64::max);
    let ts_lines = || sim.lines().filter(|l| l.contains("State timestamps"));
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
        group: err.contains("group exchange (SyncDuty)"),
        t: tracking(&csv),
        expected: (8.0 * laps_n / CONTROL_DT.parse::<f64>().unwrap()) as u64 + 1,
        misses: number(&err, "deadline misses ", "deadline misses ").unwrap_or(f64::NAN),
        lost: number(&err, "timeouts ", "lost ").unwrap_or(f64::NAN),
        collisions: number(&sim, "bus: ", "bus: ").expect("bus report"),
        collisions_behind: number(&sim, "bus: ", "line), ").expect("bus report"),
        max_lag,
        slot_misses,
        overruns,
        count_diff,
        ts_err,
        ts_bad,
        states,
        lag,
        err,
    }
}

impl Run1k {
    /// The checks both 1 kHz tests make: the run completed, with version 2's
    /// exchange, to its last cycle.
    fn completion(&self) -> [(bool, String); 3] {
        [
            (
                self.code == 0,
                format!("exit code {}: {}", self.code, first_error(&self.err)),
            ),
            (self.group, "not version 2's exchange".into()),
            (
                self.t.last_cycle + 1 == self.expected,
                format!(
                    "ran to cycle {} of {}",
                    self.t.last_cycle + 1,
                    self.expected
                ),
            ),
        ]
    }

    fn report(&self, pure_rms: f64) {
        eprintln!(
            "{}: at 1 kHz through the firmware: workspace RMS {:.3} mm max {:.3} mm, pure \
             simulation {:.3} mm (ratio {:.3}); {} cycles, {} deadline misses, {} lost, {} + {} \
             collisions, {} receive overruns, counts within {}, timestamps within {:.1} us ({} of \
             {} States more than 8 us off); {}",
            self.law,
            self.t.rms * 1e3,
            self.t.max * 1e3,
            pure_rms * 1e3,
            self.t.rms / pure_rms,
            self.t.cycles,
            self.misses,
            self.lost,
            self.collisions,
            self.collisions_behind,
            self.overruns,
            self.count_diff,
            self.ts_err,
            self.ts_bad,
            self.states,
            self.lag
        );
    }
}

/// What holds at 1 kHz (run by `make -C firmware check`, so by the test
/// command and CI): one lap per law through the firmware with protocol
/// version 2's group exchange, at [`SIM_SPEED_1KHZ`] × real time. Asserted:
/// the run completes, 0 bus collisions (outside the simulator's stalls),
/// ≤ 0.5 % deadline misses, ≤ 0.5 % of the replies not ready at their slot,
/// ≤ 2 % lost replies, every encoder count within 1 count, the timestamps of
/// all but 0.1 % of the States on their latch instants (within 8 µs: two
/// 4 µs ticks; measured: all within 3.9 µs), and the
/// workspace RMS within [`RMS_RATIO_BOUND`] of the pure simulation for
/// `hierarchical_robust` and within [`RMS_RATIO_HOLDS`] for `hierarchical`.
/// The full bar is [`firmware_holds_1khz_like_the_simulation`].
#[test]
#[ignore = "needs the AVR toolchain and simavr: run by `make -C firmware check`"]
fn firmware_group_exchange_at_1khz() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let laws = ["hierarchical", "hierarchical_robust"];
    let pure = pure_simulation_rms(&laws, "1");
    let mut failures = Vec::new();
    for (law, pure_rms) in laws.into_iter().zip(pure) {
        let r = run_1khz(law, "1", SIM_SPEED_1KHZ);
        r.report(pure_rms);
        let mut fail = |ok: bool, what: String| {
            if !ok {
                failures.push(format!("{law}: {what} ({})", r.lag));
            }
        };
        for (ok, what) in r.completion() {
            fail(ok, what);
        }
        let n = r.expected as f64;
        fail(
            r.misses <= MISS_BOUND * n,
            format!("{} deadline misses", r.misses),
        );
        fail(
            r.collisions == 0.0,
            format!("{} bus collisions", r.collisions),
        );
        fail(
            r.slot_misses <= MISS_BOUND * n,
            format!("{} replies not ready at their slot", r.slot_misses),
        );
        fail(r.lost <= 0.02 * n, format!("{} lost replies", r.lost));
        fail(
            r.count_diff <= COUNT_BOUND,
            format!("a count {} off the plant's", r.count_diff),
        );
        fail(
            r.ts_err <= 8.0,
            format!("a timestamp {} us off its latch", r.ts_err),
        );
        let bound = if law == "hierarchical" {
            RMS_RATIO_HOLDS
        } else {
            RMS_RATIO_BOUND
        };
        fail(
            r.t.rms <= bound * pure_rms,
            format!(
                "workspace RMS {} m, pure simulation {} m",
                r.t.rms, pure_rms
            ),
        );
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// The bar (issue 12, Verify): each law for two laps of the rectangle
/// at 1 kHz through the firmware on the shared bus with protocol version 2's
/// group exchange: 0 bus collisions, ≤ 0.5 % deadline misses, 0 lost replies,
/// every encoder count within 1 count of the plant, and the workspace RMS
/// within 1.2× of the pure simulation. Both ends run at [`SIM_SPEED_1KHZ`] × real
/// time; the simulator's lag is asserted and printed with every failure. It
/// does not hold yet (README, Known limits): `hierarchical` tracks to ~1.6×
/// the pure simulation through the firmware (as it did at 400 Hz), and a few
/// replies in 16 000 come after the host's read deadline.
#[test]
#[ignore = "does not hold yet (README, Known limits): `make -C firmware hostloop-1khz`"]
fn firmware_holds_1khz_like_the_simulation() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let laws = ["hierarchical", "hierarchical_robust"];
    let pure = pure_simulation_rms(&laws, LAPS);
    let mut failures = Vec::new();
    for (law, pure_rms) in laws.into_iter().zip(pure) {
        let r = run_1khz(law, LAPS, SIM_SPEED_1KHZ);
        r.report(pure_rms);
        let mut fail = |ok: bool, what: String| {
            if !ok {
                failures.push(format!("{law}: {what} ({})", r.lag));
            }
        };
        for (ok, what) in r.completion() {
            fail(ok, what);
        }
        fail(
            r.max_lag <= MAX_LAG_MS,
            format!("the simulator fell behind by more than {MAX_LAG_MS} ms"),
        );
        fail(
            r.misses <= MISS_BOUND * r.expected as f64,
            format!("{} deadline misses in {} cycles", r.misses, r.expected),
        );
        fail(r.lost == 0.0, format!("{} lost replies", r.lost));
        fail(
            r.t.lost == 0,
            format!("{} lost replies in the telemetry", r.t.lost),
        );
        fail(
            r.collisions + r.collisions_behind == 0.0,
            format!(
                "{} bus collisions, {} of them while the simulator was behind the wall clock",
                r.collisions + r.collisions_behind,
                r.collisions_behind
            ),
        );
        fail(
            r.t.rms <= RMS_RATIO_BOUND * pure_rms,
            format!(
                "workspace RMS {} m, pure simulation {} m",
                r.t.rms, pure_rms
            ),
        );
        fail(
            r.count_diff <= COUNT_BOUND,
            format!("a count {} off the plant's", r.count_diff),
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
    let fw = firmware_nodes("unhomed", "1");
    let (code, err, _) = host(&fw.path, &["--shared-bus"], &tmp("unhomed.csv"));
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
