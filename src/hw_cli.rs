//! `anat run`, the hardware loop on the motor nodes' serial port, and
//! `anat mcu-sim`, the emulator of those nodes on a pseudo-terminal. The
//! logic is in `anat_hw::hwloop` and `anat_hw::emulator`; this module parses
//! options, opens ports, handles Ctrl-C and prints.

use crate::config::{ControlArgs, ExperimentArgs, LawArg, ModelArgs, Preset, TrajectoryArgs};
use crate::error::{AppError, AppResult};
use crate::experiment::{self, with_model, DofTask};
use anat_core::control::registry;
use anat_core::experiment::anat_rest;
use anat_core::{Controller, DynModel, Ik, Law, Model, SimConfig};
use anat_hw::drive::{anat_drives, channel_layout};
use anat_hw::emulator::{Clock, Emulator, EmulatorConfig};
use anat_hw::hwloop::{
    hold_low_wakeup_latency, lock_memory, node_maps, set_realtime_priority, status_names,
    CycleRecord, HostConfig, HwLoop, Pacing, Reference, RunReport, StartupError, StopReason,
    Workspace, EXIT_STARTUP,
};
use anat_hw::lockstep::Lockstep;
use anat_hw::transport::{SerialTransport, Transport, BAUD};
use clap::Args;
use nalgebra::SVector;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Exit code for bad options (as clap's usage errors).
const EXIT_USAGE: u8 = 2;
/// Exit code when the telemetry file cannot be written (the loop's own
/// codes, 0 and 3–8, come from [`anat_hw::hwloop::RunReport::exit_code`]).
const EXIT_TELEMETRY: u8 = 1;

const RUN_AFTER_HELP: &str = "\
The model, trajectory and control options are those of `anat` (same names,
units and defaults, also from --config), except that one law runs and the
default is one lap (8 s of the paper's rectangle), sampled through the
closed-loop IK at each cycle. The hardware loop drives the ANAT's 5 joints
through its drives (anat_hw::drive::anat_drives): a --urdf must have 5 active
joints. The robot must stand at the
rest posture (within 0.05 m or rad per joint) with homed encoders (count 0 =
joint position 0), or, with --home-at-rest, be parked there: the counts read at
start-up are then taken as the rest posture (the offsets are printed at the
end). Nodes: addresses 1..N, the first 5-N of them drive two joints, the others
one, in joint order.

One port is one line (protocol version 2, 2 Mbaud). Each cycle the host sends
one broadcast SyncDuty carrying every node's duties, and the nodes (addresses
1..N) answer in fixed time slots, in address order, so their replies never
overlap on a shared return line (an RS-485 bus; docs/protocol.md section 7):
for 3 nodes the exchange takes 860 us of the 1 ms period. --shared-bus also
polls the retries (one GetState in flight at a time); --per-node sends
version 1's one SetDuty per node instead of the group command.

Telemetry (--telemetry, one row per cycle, SI units): measured q, estimated v,
desired q_d, tool position x (from q) and x_d, torque and duty sent, lost
replies, busy time and wake-up latency (us).

Exit codes: 0 completed; 2 bad options or plan rejected; 3 start-up failed
(port, a node not answering, wrong node, not at the rest posture); 4
interrupted (Ctrl-C, SIGTERM); 5 link lost (a node's newest state older than
--max-state-age-ms, a transport error, or a node that did not acknowledge the
final Disable); 6 node
fault (watchdog, e-stop, over-current) or refused set-point; 7 a non-finite
torque from the controller (never sent) or a measured joint outside its limits
(beyond 0.05 m or rad); 8 IK or controller failure; 1 the telemetry file could
not be written. Whatever the reason, every node is sent Disable (PWM off)
before exit.";

const MCU_AFTER_HELP: &str = "\
Prints `pty: PATH` as its first line: point `anat run --port PATH` at it.
Then one line per node event (enabled, disabled, configured, e-stop, watchdog,
over-current) and, at exit (Ctrl-C, SIGTERM or --duration), each node's state
and counters.

Assumed drives (anat_hw::drive::anat_drives): 24 V supply, R = 2 ohm,
k_t = 0.05 N m/A; joints 2-5 through 100:1 gears (eta 0.8) with 400 counts per
motor revolution (40 000 per joint revolution); the lift through a 4 mm ball
screw (eta 0.9) with 4000 counts/rev (1 um) and a holding brake while the
bridge is off. Over-current trip 8 A. The plant is anat-core's simulator
(--preset) at 1 kHz: in real time (default) or, with --lockstep, one period
per round of set-points (plant time then follows the host, not the wall clock).";

/// Options of `anat run`.
#[derive(Args, Debug, Clone, PartialEq)]
#[command(after_help = RUN_AFTER_HELP)]
pub struct RunArgs {
    /// Serial port of the motor nodes (a USB adapter, or the pty that
    /// `anat mcu-sim` prints); opened 8N1 without toggling DTR.
    #[arg(long, value_name = "PATH")]
    pub port: String,
    /// TOML file with `anat`'s option keys (model, trajectory, control;
    /// simulation and output keys are ignored here); flags override it.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The control law [default: hierarchical]
    #[arg(long, short = 'c', value_name = "NAME", help_heading = "Control")]
    pub controller: Option<LawArg>,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub control: ControlArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub traj: TrajectoryArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub robot: ModelArgs,
    #[command(flatten)]
    #[allow(missing_docs)]
    pub link: LinkArgs,
    /// Telemetry CSV, one row per cycle.
    #[arg(long, value_name = "PATH", default_value = "out/hw_run.csv")]
    pub telemetry: PathBuf,
}

/// The link to the motor nodes and the loop's timing and safety: the
/// options `anat run` and `anat identify --port` share.
#[derive(Args, Debug, Clone, PartialEq)]
pub struct LinkArgs {
    /// Baud rate.
    #[arg(long, default_value_t = BAUD)]
    pub baud: u32,
    /// Motor nodes on the line (3..=5 for the 5 joints).
    #[arg(long, default_value_t = 3)]
    pub nodes: usize,
    /// Node watchdog timeout, ms (1..=10000).
    #[arg(long, default_value_t = 50, value_parser = clap::value_parser!(u16).range(1..=10000))]
    pub watchdog_ms: u16,
    /// Oldest node state the controller acts on, ms: a missing reply is
    /// bridged on the node's last good state while that is younger; older
    /// stops the run (exit 5). Must be > the control period and < --watchdog-ms
    /// (default: 40, with --free-run 500; see docs/protocol.md section 7).
    #[arg(long, value_name = "MS", value_parser = clap::value_parser!(u32).range(1..=10000))]
    pub max_state_age_ms: Option<u32>,
    /// Re-sends per missing reply (in-cycle GetState rounds) and per start-up request.
    #[arg(long, default_value_t = 3)]
    pub retries: u32,
    /// Kept for scripts: asking for SCHED_FIFO is the default (see --no-rt).
    #[arg(long, conflicts_with = "no_rt")]
    pub rt: bool,
    /// Do not ask for SCHED_FIFO. By default the loop thread asks for it (and
    /// locks memory, and holds the CPUs' wake-up latency at 0 µs through
    /// /dev/cpu_dma_latency) and, where refused, runs at normal priority,
    /// saying so in one line.
    #[arg(long)]
    pub no_rt: bool,
    /// SCHED_FIFO priority of the loop thread.
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub rt_priority: i32,
    /// No deadlines: each cycle waits for its replies (for `anat mcu-sim --lockstep`).
    #[arg(long)]
    pub free_run: bool,
    /// Wait this long after opening the port (a node that resets on open boots).
    #[arg(long, default_value_t = 0, value_name = "MS")]
    pub boot_wait_ms: u64,
    /// The arm is parked at the rest posture: take the current encoder counts
    /// as that posture (incremental encoders, no homing switches). Without it
    /// count 0 must be joint position 0, and an arm away from the rest posture
    /// is refused.
    #[arg(long)]
    pub home_at_rest: bool,
    /// The nodes share the port's return line (RS-485 bus): one request in
    /// flight at a time, each node's reply awaited (up to --exchange-timeout-us)
    /// before the next node's request, so that the replies never overlap
    /// (protocol section 7).
    #[arg(long)]
    pub shared_bus: bool,
    /// One SetDuty per node (the exchange of protocol version 1) instead of
    /// the group SyncDuty: for nodes on separate links; on a shared return
    /// line only with --shared-bus (polled, ~400 Hz).
    #[arg(long)]
    pub per_node: bool,
    /// With --shared-bus: how long a reply is awaited before the next node is
    /// asked anyway, us.
    #[arg(long, default_value_t = 2000, value_parser = clap::value_parser!(u32).range(100..=100_000))]
    pub exchange_timeout_us: u32,
    /// The plant's clock runs at S x the wall clock: for a simulated plant
    /// slower than real time (`anat_sim --speed S`). Every wait, timeout and
    /// deadline of the loop is stretched by 1/S on the wall clock; the control
    /// period, the trajectory time, --watchdog-ms, --max-state-age-ms and the
    /// telemetry stay on the plant's clock. 0 < S <= 1 (docs/protocol.md
    /// section 7).
    #[arg(long, value_name = "S", default_value_t = 1.0)]
    pub sim_speed: f64,
    /// Run on a simulator's clock instead of the wall clock: FILE is the clock
    /// file `anat_sim --lockstep FILE` made. The simulator steps only while the
    /// host waits, so each reply is seen at the simulated time it was sent and
    /// the host's computing takes no simulated time: the run shows the
    /// firmware, the bus and the law cycle-exact, however loaded the machine
    /// (docs/protocol.md section 7). Implies --no-rt.
    #[arg(long, value_name = "FILE", conflicts_with_all = ["sim_speed", "free_run"])]
    pub lockstep: Option<std::path::PathBuf>,
}

/// Options of `anat mcu-sim`.
#[derive(Args, Debug, Clone, PartialEq)]
#[command(after_help = MCU_AFTER_HELP)]
pub struct McuSimArgs {
    /// Motor nodes to emulate (3..=5 for the 5 joints).
    #[arg(long, default_value_t = 3)]
    pub nodes: usize,
    /// Baud rate of the emulated line (used with --byte-timing).
    #[arg(long, default_value_t = BAUD)]
    pub baud: u32,
    /// Emulate the wire time of every byte (10 bit times at --baud: 5 us at
    /// 2 Mbaud): a reply is sent when request and reply would have crossed the line.
    #[arg(long)]
    pub byte_timing: bool,
    /// Plant advances one period per round of set-points, not with the wall clock.
    #[arg(long)]
    pub lockstep: bool,
    /// Simulator preset of the plant.
    #[arg(long, value_enum, default_value_t = Preset::Realistic)]
    pub preset: Preset,
    /// Seed of the plant's torque noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Address of a node that is absent (never answers); repeatable.
    #[arg(long, value_name = "ADDR")]
    pub absent: Vec<u8>,
    /// Exit after this many seconds.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Kept for scripts: asking for SCHED_FIFO is the default (see --no-rt).
    #[arg(long, conflicts_with = "no_rt")]
    pub rt: bool,
    /// Do not ask for SCHED_FIFO. By default the emulator asks for SCHED_FIFO 81
    /// (and holds the CPUs' wake-up latency at 0 µs through
    /// /dev/cpu_dma_latency) and, where refused, runs at normal priority,
    /// saying so in one line.
    #[arg(long)]
    pub no_rt: bool,
    /// The emulated robot's own URDF (the ANAT's joints 1–5 active, tip
    /// `tool`, joints 6 and 7 locked at 0; armature from its
    /// `<transmission>`s) [default: the embedded ANAT]
    #[arg(long, value_name = "FILE")]
    pub plant_urdf: Option<PathBuf>,
}

fn stop_flag() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let s = Arc::clone(&stop);
    if let Err(e) = ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)) {
        eprintln!("warning: no Ctrl-C handler: {e}");
    }
    stop
}

impl RunArgs {
    /// The experiment these options describe, resolved as `anat` resolves it
    /// (the config file first, the flags over it), with `run`'s defaults: one
    /// law, hierarchical, and one lap.
    fn settings(&self) -> AppResult<crate::config::Settings> {
        let controller = match self.controller {
            None => None,
            Some(LawArg::One(l)) => Some(vec![LawArg::One(l)]),
            Some(LawArg::All) => {
                return Err(AppError::input(
                    "`anat run` drives one control law at a time; `all` is for simulation",
                ))
            }
        };
        let exp = ExperimentArgs {
            config: self.config.clone(),
            controller,
            control: self.control.clone(),
            traj: self.traj.clone(),
            robot: self.robot.clone(),
            ..Default::default()
        };
        let (mut s, _) = exp.resolve(&[Law::Hierarchical])?;
        if s.controllers.len() != 1 {
            return Err(AppError::input(format!(
                "`anat run` drives one control law at a time; the config file names {}",
                s.controllers.len()
            )));
        }
        if s.laps.is_none() && s.duration.is_none() {
            s.laps = Some(1);
        }
        Ok(s)
    }
}

const JOINT_UNITS: [&str; 5] = ["m", "rad", "rad", "rad", "rad"];

pub(crate) fn csv_header(w: &mut impl Write) -> std::io::Result<()> {
    let mut h = String::from("cycle,t_s,wall_s");
    for (name, unit) in [
        ("q", None),
        ("v", Some("_s")),
        ("q_d", None),
        ("tau", Some("")),
    ] {
        for (j, u) in JOINT_UNITS.iter().enumerate() {
            let unit = match (name, unit) {
                ("tau", _) => (if j == 0 { "N" } else { "Nm" }).to_string(),
                (_, Some(s)) => format!("{u}{s}"),
                _ => (*u).to_string(),
            };
            h.push_str(&format!(",{name}{}_{unit}", j + 1));
        }
    }
    h.push_str(",x_m,y_m,z_m,x_d_m,y_d_m,z_d_m");
    for j in 1..=5 {
        h.push_str(&format!(",duty{j}"));
    }
    h.push_str(",lost,busy_us,late_us");
    writeln!(w, "{h}")
}

pub(crate) fn csv_row(w: &mut impl Write, r: &CycleRecord<5>) -> std::io::Result<()> {
    write!(w, "{},{:.6},{:.6}", r.cycle, r.t, r.wall)?;
    for v in [&r.q, &r.v, &r.q_d, &r.tau] {
        for x in v.iter() {
            write!(w, ",{x:.7e}")?;
        }
    }
    for v in [&r.x, &r.x_d] {
        for x in v.iter() {
            write!(w, ",{x:.7e}")?;
        }
    }
    for d in r.duty {
        write!(w, ",{d}")?;
    }
    writeln!(w, ",{},{},{}", r.lost, r.busy_us, r.late_us)
}

/// `anat run`: the hardware loop (exit codes in the command's help).
pub fn run_hardware(args: RunArgs) -> ExitCode {
    let usage = |msg: String| {
        eprintln!("error: {msg}");
        ExitCode::from(EXIT_USAGE)
    };
    let settings = match args.settings() {
        Ok(s) => s,
        Err(e) => return usage(e.to_string()),
    };
    match with_model(
        &settings.robot,
        HwTask {
            args: &args,
            s: &settings,
        },
    ) {
        Ok(code) => code,
        Err(e) => usage(e.to_string()),
    }
}

/// `anat run` once the model's DOF is known: the loop drives the ANAT's five
/// joints, so any other DOF is refused.
struct HwTask<'a> {
    args: &'a RunArgs,
    s: &'a crate::config::Settings,
}

impl DofTask for HwTask<'_> {
    type Output = ExitCode;

    fn run<const N: usize>(self, model: Model<N>) -> AppResult<ExitCode> {
        let any: Box<dyn std::any::Any> = Box::new(model);
        let model = any.downcast::<Model<5>>().map_err(|_| {
            AppError::input(format!(
                "the hardware loop drives the ANAT's 5 joints (its drives, anat_hw::drive::anat_drives); this model has {N} active joints"
            ))
        })?;
        let plan = experiment::plan(*model, self.s)?;
        Ok(run_plan(self.args, self.s.controllers[0], &plan))
    }

    fn run_dyn(self, model: DynModel) -> AppResult<ExitCode> {
        Err(AppError::Dof {
            dof: model.dof(),
            reason: "the hardware loop drives the ANAT's 5 joints (its drives, anat_hw::drive::anat_drives)".into(),
        })
    }
}

/// A hardware-loop run's settings that are not options: what `anat run` and
/// `anat identify --port` pass to [`drive`].
pub struct Drive<'a> {
    /// The serial port.
    pub port: &'a str,
    /// The link options.
    pub link: &'a LinkArgs,
    /// The model the loop drives (the ANAT's 5 joints).
    pub model: &'a Model<5>,
    /// Where the arm stands at start-up (and the homing posture).
    pub q_start: SVector<f64, 5>,
    /// Control period, s.
    pub control_dt: f64,
    /// Trajectory time to run, s.
    pub duration: f64,
    /// What the start line says is run (e.g. "8.000 s of the trajectory (1 lap(s))").
    pub what: String,
}

/// What [`drive`] gives back: the loop's report, and the rows the consumer
/// could not take in time (a queue of 4 s of cycles at 1 kHz).
pub struct Driven {
    /// The loop's report.
    pub report: RunReport<5>,
    /// Cycles dropped because the consumer fell behind.
    pub dropped: u64,
}

/// Runs the hardware loop (port, --rt, Ctrl-C): `consume` sees every cycle
/// on its own thread, so a slow consumer (a disk, a progress bar) never
/// stalls the loop past its state-age bound. Prints the start line and,
/// after the safe stop, the outcome (`print_outcome`). `Err` is the exit
/// code of a run that could not start (2 bad options, 3 no port).
pub fn drive<F: FnMut(CycleRecord<5>) + Send>(
    d: &Drive<'_>,
    ctrl: &mut dyn Controller<5>,
    reference: &mut dyn Reference<5>,
    consume: F,
) -> Result<Driven, u8> {
    let usage = |msg: String| {
        eprintln!("error: {msg}");
        EXIT_USAGE
    };
    let link = d.link;
    let Some(layout) = channel_layout(5, link.nodes) else {
        return Err(usage(format!(
            "--nodes {} cannot drive 5 joints (3..=5)",
            link.nodes
        )));
    };
    let Some(nodes) = node_maps(&layout) else {
        return Err(usage("too many nodes".into()));
    };
    let mut cfg = if link.free_run {
        HostConfig::free_run(d.duration)
    } else {
        HostConfig::realtime(d.duration)
    };
    cfg.control_dt = Duration::from_secs_f64(d.control_dt);
    cfg.watchdog_ms = link.watchdog_ms;
    if let Some(ms) = link.max_state_age_ms {
        cfg.max_state_age = Duration::from_millis(u64::from(ms));
    }
    cfg.retries = link.retries;
    cfg.home_at_rest = link.home_at_rest;
    cfg.shared_bus = link.shared_bus;
    cfg.group = !link.per_node;
    cfg.exchange_timeout = Duration::from_micros(u64::from(link.exchange_timeout_us));
    cfg.sim_speed = link.sim_speed;
    // Bad settings are refused before the port is touched.
    cfg.check().map_err(|e| usage(e.to_string()))?;

    let port = match SerialTransport::open(d.port, link.baud) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: cannot open {}: {e}", d.port);
            return Err(EXIT_STARTUP);
        }
    };
    let mut port = match &link.lockstep {
        None => Lockstep::wall(port),
        Some(path) => match Lockstep::open(port, path) {
            Ok(p) => p,
            Err(e) => {
                eprintln!("error: lockstep clock {}: {e}", path.display());
                return Err(EXIT_STARTUP);
            }
        },
    };
    if link.boot_wait_ms > 0 {
        let until = port.now() + cfg.wall_time(Duration::from_millis(link.boot_wait_ms));
        port.sleep_until(until);
    }
    let stop = stop_flag();
    // On a simulator's clock, priority buys nothing.
    let rt = !link.no_rt && link.lockstep.is_none();
    // Held for the whole run; dropped (the request withdrawn) on return.
    let _wakeup = rt.then(wakeup_latency_or_note).flatten();
    if rt {
        match set_realtime_priority(link.rt_priority) {
            Ok(()) => {
                if let Err(e) = lock_memory() {
                    eprintln!("note: mlockall failed ({e}); memory not locked");
                }
            }
            Err(e) => eprintln!(
                "note: SCHED_FIFO refused ({e}); the loop runs at normal priority (--no-rt: do not ask)"
            ),
        }
    }
    let mut hw = HwLoop::new(port, d.model, anat_drives(), nodes, cfg, d.q_start)
        .map_err(|e| usage(e.to_string()))?;
    let dt = d.control_dt;
    eprintln!(
        "{} on {} ({} nodes, channels {:?}), control period {} s ({:.0} Hz){}, \
         {}, watchdog {} ms, max state age {} ms{}{}{}",
        ctrl.name(),
        d.port,
        link.nodes,
        layout,
        dt,
        1.0 / dt,
        if cfg.pacing == Pacing::FreeRun {
            " free run"
        } else {
            ""
        },
        d.what,
        link.watchdog_ms,
        cfg.max_state_age.as_millis(),
        match (link.per_node, link.shared_bus) {
            (false, false) => ", group exchange (SyncDuty)",
            (false, true) => ", group exchange (SyncDuty), retries polled",
            (true, true) => ", per-node SetDuty, one request at a time",
            (true, false) => ", per-node SetDuty",
        },
        if link.home_at_rest {
            ", encoders homed at the rest posture"
        } else {
            ""
        },
        if let Some(path) = &link.lockstep {
            format!(", lockstep on the simulator's clock ({})", path.display())
        } else if cfg.sim_speed == 1.0 {
            String::new()
        } else {
            format!(
                ", plant clock at {}x the wall clock (--sim-speed: every wait x {})",
                cfg.sim_speed,
                1.0 / cfg.sim_speed
            )
        }
    );
    let (tx, rx) = std::sync::mpsc::sync_channel::<CycleRecord<5>>(4096);
    let mut consume = consume;
    let mut dropped = 0u64;
    let report = std::thread::scope(|s| {
        s.spawn(move || rx.into_iter().for_each(&mut consume));
        let r = hw.run_reference(ctrl, reference, &stop, &mut |r| {
            if tx.try_send(*r).is_err() {
                dropped += 1;
            }
        });
        drop(tx);
        r
    });
    print_outcome(link, &report);
    Ok(Driven { report, dropped })
}

/// After a run: the reason, the hints, homing, the safe stop, statistics.
fn print_outcome(link: &LinkArgs, report: &RunReport<5>) {
    let st = &report.stats;
    if report.exit_code() == 0 {
        eprintln!("run {}", report.reason);
    } else {
        eprintln!("error: {}", report.reason);
        if matches!(
            report.reason,
            StopReason::Startup(StartupError::AwayFromStart { .. })
        ) {
            eprintln!(
                "hint: the arm is not at the rest posture (a run that stopped leaves it where it \
                 stopped; nothing brings it back). Against `anat mcu-sim`: restart the emulator, \
                 its arm starts at rest. A real arm: move it to the rest posture{}",
                if link.home_at_rest {
                    ""
                } else {
                    "; with incremental encoders parked there, --home-at-rest takes the present \
                     counts as that posture"
                }
            );
        }
        if st.cycles > 0 {
            eprintln!(
                "note: the arm stopped mid-path; the next run starts only from the rest posture \
                 (against `anat mcu-sim`: restart it)"
            );
        }
        if matches!(report.reason, StopReason::LinkLost { .. })
            && !link.shared_bus
            && link.per_node
            && link.nodes > 1
        {
            eprintln!(
                "hint: several nodes on one RS-485 line answer on a shared return line: \
                 --shared-bus (and a --control-dt the bus can carry, e.g. 0.0025) keeps their replies apart"
            );
        }
    }
    if let Some(h) = &report.homing {
        let joints: Vec<String> = (0..5)
            .map(|j| {
                format!(
                    "joint {} count {} + {} = {:.6} {}",
                    j + 1,
                    h.raw[j],
                    h.offset[j],
                    anat_drives()[j].position(i64::from(h.raw[j]) + h.offset[j]),
                    JOINT_UNITS[j]
                )
            })
            .collect();
        eprintln!(
            "homing (--home-at-rest): counts read at start-up taken as the rest posture: {}",
            joints.join(", ")
        );
    }
    let sd = &report.shutdown;
    if sd.not_acknowledged.is_empty() {
        eprintln!(
            "safe stop: PWM off (Disable) acknowledged by nodes {:?}",
            sd.disabled
        );
    } else {
        eprintln!(
            "safe stop: Disable broadcast; nodes {:?} acknowledged, nodes {:?} did not{} \
             (their watchdog turns the PWM off within {} ms)",
            sd.disabled,
            sd.not_acknowledged,
            sd.error
                .as_ref()
                .map(|e| format!(" ({e})"))
                .unwrap_or_default(),
            link.watchdog_ms
        );
    }
    eprintln!("{st}");
    if st.cycles > 0 {
        eprintln!(
            "tracking (measured joints): workspace RMS {:.3} mm, max {:.3} mm",
            report.metrics.ws_rms * 1e3,
            report.metrics.ws_max * 1e3
        );
    }
    for (node, s) in &report.shutdown.node_stats {
        eprintln!(
            "node {node}: rx {} crc {} framing {} rejected {} watchdog {}",
            s.rx_frames, s.crc_errors, s.framing_errors, s.rejected, s.watchdog_trips
        );
    }
}

fn run_plan(args: &RunArgs, law: Law, plan: &experiment::Plan<5>) -> ExitCode {
    let usage = |msg: String| {
        eprintln!("error: {msg}");
        ExitCode::from(EXIT_USAGE)
    };
    let model = &plan.model;
    let rest = plan.q0;
    let mut ctrl = match registry::build(law, model, &plan.params) {
        Ok(c) => c,
        Err(e) => return usage(format!("{law}: {e}")),
    };
    let mut ik = match Ik::new(model, rest, plan.ik_cfg) {
        Ok(ik) => ik,
        Err(e) => return usage(format!("IK: {e}")),
    };
    if let Some(dir) = args
        .telemetry
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
    {
        if let Err(e) = std::fs::create_dir_all(dir) {
            eprintln!("error: cannot create {}: {e}", dir.display());
            return ExitCode::from(EXIT_TELEMETRY);
        }
    }
    let mut csv = match File::create(&args.telemetry) {
        Ok(f) => BufWriter::new(f),
        Err(e) => {
            eprintln!("error: cannot create {}: {e}", args.telemetry.display());
            return ExitCode::from(EXIT_TELEMETRY);
        }
    };
    let mut csv_error = csv_header(&mut csv).err();
    let d = Drive {
        port: &args.port,
        link: &args.link,
        model,
        q_start: rest,
        control_dt: plan.control_dt,
        duration: plan.duration,
        what: format!(
            "{:.3} s of the trajectory ({} lap(s))",
            plan.duration, plan.laps
        ),
    };
    eprint!("anat run: ");
    // The file is written off the loop thread (`drive`): a write that
    // blocks must not stall the loop past its state-age bound.
    let driven = drive(
        &d,
        &mut ctrl,
        &mut Workspace {
            ik: &mut ik,
            traj: &plan.traj,
        },
        |r| {
            if csv_error.is_none() {
                csv_error = csv_row(&mut csv, &r).err();
            }
        },
    );
    let driven = match driven {
        Ok(d) => d,
        Err(code) => return ExitCode::from(code),
    };
    if csv_error.is_none() {
        csv_error = csv.flush().err();
    }
    if csv_error.is_none() && driven.dropped > 0 {
        csv_error = Some(std::io::Error::other(format!(
            "{} rows dropped (the file could not be written fast enough)",
            driven.dropped
        )));
    }
    let code = driven.report.exit_code();
    match csv_error {
        Some(e) => {
            eprintln!("error: telemetry {}: {e}", args.telemetry.display());
            if code == 0 {
                return ExitCode::from(EXIT_TELEMETRY);
            }
        }
        None => eprintln!("telemetry: {}", args.telemetry.display()),
    }
    ExitCode::from(code)
}

/// `anat mcu-sim`: emulated motor nodes on a pseudo-terminal. Exit codes:
/// 0 stopped (Ctrl-C, SIGTERM, --duration); 2 bad options; 3 no
/// pseudo-terminal; 5 the line failed; 1 the plant diverged.
pub fn run_mcu_sim(args: McuSimArgs) -> ExitCode {
    let usage = |msg: String| {
        eprintln!("error: {msg}");
        ExitCode::from(EXIT_USAGE)
    };
    let Some(layout) = channel_layout(5, args.nodes) else {
        return usage(format!(
            "--nodes {} cannot drive 5 joints (3..=5)",
            args.nodes
        ));
    };
    if args.baud == 0 {
        return usage("--baud must be > 0".into());
    }
    let sim = SimConfig {
        seed: args.seed,
        ..args.preset.config()
    };
    let clock = if args.lockstep {
        Clock::LockStep
    } else {
        Clock::RealTime
    };
    let mut cfg = EmulatorConfig::new(layout.clone(), clock);
    cfg.absent = args.absent.clone();
    if args.byte_timing {
        cfg.byte_time = Some(EmulatorConfig::byte_time_at(args.baud));
    }
    let plant = match &args.plant_urdf {
        Some(p) => match experiment::plant_model(
            &crate::config::RobotSpec::Anat { q6: 0.0, q7: 0.0 },
            p,
            &[],
            &Model::anat(),
        ) {
            Ok(m) => m,
            Err(e) => return usage(e.to_string()),
        },
        None => Model::anat(),
    };
    let mut emu = match Emulator::new(&plant, sim, anat_rest(), anat_drives(), cfg) {
        Ok(e) => e,
        Err(e) => return usage(e.to_string()),
    };
    let (master, slave) = match serialport::TTYPort::pair() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: cannot create a pseudo-terminal: {e}");
            return ExitCode::from(3);
        }
    };
    let path = serialport::SerialPort::name(&slave).unwrap_or_default();
    // The first line, flushed: scripts and tests wait for it.
    let mut out = std::io::stdout();
    let _ = writeln!(out, "pty: {path}");
    let _ = out.flush();
    let _ = writeln!(
        out,
        "emulating {} nodes (channels {layout:?}), {} preset, {}, {} baud{}; Ctrl-C stops",
        args.nodes,
        args.preset.name(),
        if args.lockstep {
            "lock-step"
        } else {
            "real time"
        },
        args.baud,
        if args.byte_timing {
            " with byte timing"
        } else {
            ""
        }
    );
    let _ = out.flush();
    let stop = stop_flag();
    if let Some(d) = args.duration {
        let s = Arc::clone(&stop);
        let d = Duration::from_secs_f64(d.max(0.0));
        std::thread::spawn(move || {
            std::thread::sleep(d);
            s.store(true, Ordering::SeqCst);
        });
    }
    let _wakeup = (!args.no_rt).then(wakeup_latency_or_note).flatten();
    // Before `run`: the plant's thread inherits the policy.
    if !args.no_rt {
        if let Err(e) = set_realtime_priority(81) {
            eprintln!(
                "note: SCHED_FIFO refused ({e}); the emulator runs at normal priority (--no-rt: do not ask)"
            );
        }
    }
    let mut port = SerialTransport::from_port(Box::new(master));
    let result = emu.run(&mut port, &stop, |e| {
        let mut out = std::io::stdout();
        let _ = writeln!(out, "event: {e}");
        let _ = out.flush();
    });
    // Keep the slave open until here: with no slave open, reads on the
    // master fail (POLLHUP) between two hosts.
    drop(slave);
    for n in emu.nodes() {
        let s = n.stats();
        println!(
            "node {}: {:?}, status {}, duty {:?}, rx {} crc {} framing {} rejected {} watchdog {}",
            n.address().get(),
            n.mode(),
            status_names(n.status()),
            n.duty(),
            s.rx_frames,
            s.crc_errors,
            s.framing_errors,
            s.rejected,
            s.watchdog_trips
        );
    }
    println!(
        "plant: {} periods ({:.3} s), overruns {}, plant thread behind the line by at most {} periods",
        emu.steps(),
        emu.simulator().time(),
        emu.overruns(),
        emu.plant_lag()
    );
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(anat_hw::emulator::EmulatorError::Plant(e)) => {
            eprintln!("error: plant: {e}");
            ExitCode::from(1)
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(5)
        }
    }
}

/// The CPUs' wake-up latency held low for as long as the guard lives, or a
/// one-line note of why not (the run goes on without).
fn wakeup_latency_or_note() -> Option<anat_hw::hwloop::WakeupLatencyGuard> {
    match hold_low_wakeup_latency() {
        Ok(g) => Some(g),
        Err(e) => {
            eprintln!("note: /dev/cpu_dma_latency refused ({e}); CPU wake-up latency not held low");
            None
        }
    }
}
