//! Options of the experiment: the command-line flags, the same keys in a TOML
//! file (`--config`), and their resolution into concrete [`Settings`]
//! (flags override the file, the file overrides the defaults).

use crate::error::{AppError, AppResult};
use anat_core::SimConfig;
use clap::{Args, ValueEnum};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// Default control laws of `simulate`: the paper's law, its robust variant (it
/// rejects the lift's unmodelled Coulomb friction) and the three baselines.
pub const DEFAULT_CONTROLLERS: [ControllerKind; 5] = [
    ControllerKind::Hierarchical,
    ControllerKind::HierarchicalRobust,
    ControllerKind::PdGravity,
    ControllerKind::ComputedTorque,
    ControllerKind::SlotineLi,
];

/// Every control law, in table order.
pub const ALL_CONTROLLERS: [ControllerKind; 5] = [
    ControllerKind::Hierarchical,
    ControllerKind::HierarchicalRobust,
    ControllerKind::PdGravity,
    ControllerKind::ComputedTorque,
    ControllerKind::SlotineLi,
];

/// Default laps of the trajectory.
pub const DEFAULT_LAPS: u32 = 2;
/// Default time per rectangle edge / line leg; a circle lap takes 4× this [s].
pub const DEFAULT_EDGE_TIME: f64 = 2.0;
/// Default natural frequency of the computed-torque baseline [rad/s].
pub const DEFAULT_WN: f64 = 20.0;
/// Default robust gain: this factor × the model's Coulomb friction per joint.
pub const DEFAULT_ROBUST_K_FACTOR: f64 = 1.5;
/// Default boundary layer of the robust term on revolute joints [rad/s].
pub const DEFAULT_ROBUST_PHI_REVOLUTE: f64 = 0.05;
/// Default boundary layer of the robust term on prismatic joints [m/s].
pub const DEFAULT_ROBUST_PHI_PRISMATIC: f64 = 0.002;
/// Default output directory.
pub const DEFAULT_OUT: &str = "out";

/// A control law.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's hierarchical sliding-mode law, eq. (24), gains --kp/--kd.
    Hierarchical,
    /// Eq. (24) plus the reaching term k·sat(S/φ) (--robust-k, --robust-phi).
    HierarchicalRobust,
    /// PD + gravity compensation, gains --kp/--kd.
    PdGravity,
    /// Computed torque (feedback linearisation), critically damped at --wn.
    ComputedTorque,
    /// Slotine-Li passivity-based law (non-adaptive), Λ = Kp/Kd, K_D = Kd.
    SlotineLi,
    /// All of the above.
    All,
}

impl ControllerKind {
    /// The name used in tables and file names (the core's `Controller::name`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Hierarchical => "hierarchical",
            Self::HierarchicalRobust => "hierarchical_robust",
            Self::PdGravity => "pd_gravity",
            Self::ComputedTorque => "computed_torque",
            Self::SlotineLi => "slotine_li",
            Self::All => "all",
        }
    }
}

/// A simulator preset.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum Preset {
    /// Exact sensing, no Coulomb friction, no saturation, no noise.
    Ideal,
    /// 40 000 counts/rev encoders (1 µm on the lift), velocity by filtered
    /// differentiation (100 Hz), Coulomb friction, torque saturation, noise.
    Realistic,
}

impl Preset {
    /// The preset's name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ideal => "ideal",
            Self::Realistic => "realistic",
        }
    }
    /// The core's simulator configuration of this preset.
    pub fn config(self) -> SimConfig {
        match self {
            Self::Ideal => SimConfig::ideal(),
            Self::Realistic => SimConfig::realistic(),
        }
    }
}

/// A workspace trajectory shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum, Deserialize)]
#[serde(rename_all = "snake_case")]
#[value(rename_all = "snake_case")]
pub enum TrajectoryKind {
    /// The paper's experiment: 0.10 m × 0.08 m rectangle from the rest tool
    /// position, first edge along −x, second edge tilted 30° (the lift moves).
    Rectangle,
    /// 0.10 m along −x from the rest tool position and back.
    Line,
    /// Circle of radius 0.04 m in the horizontal plane through the rest tool
    /// position (centre 0.04 m along −x from it).
    Circle,
    /// Waypoints from the file given with --csv.
    Csv,
}

/// Options of one experiment, shared by `simulate` and `sweep`. Every field is
/// optional so that the flags can override a `--config` file.
#[derive(Args, Deserialize, Debug, Clone, Default, PartialEq)]
#[serde(deny_unknown_fields, rename_all = "kebab-case")]
pub struct ExperimentArgs {
    /// TOML file with any of these options as keys (long names, e.g.
    /// `laps = 3`, `kp = [100, 35, 20, 25, 20]`, `controller = ["hierarchical"]`);
    /// flags given on the command line override it. Relative paths inside it
    /// are taken relative to the file's folder.
    #[arg(long, value_name = "FILE")]
    #[serde(skip)]
    pub config: Option<PathBuf>,

    /// Control laws to run, comma-separated, or `all`
    /// [default: hierarchical,hierarchical_robust,pd_gravity,computed_torque,slotine_li; for `sweep`: all]
    #[arg(
        long,
        short = 'c',
        value_delimiter = ',',
        value_name = "NAME[,NAME...]",
        help_heading = "Control"
    )]
    #[serde(default, deserialize_with = "controllers_from_toml")]
    pub controller: Option<Vec<ControllerKind>>,

    /// Proportional gains Kp, one per joint, comma-separated [N/m for the
    /// prismatic joint 1, N·m/rad for revolute joints]; for pd_gravity,
    /// hierarchical and slotine_li [default: the paper's 100,35,20,25,20]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "LIST",
        help_heading = "Control"
    )]
    pub kp: Option<Vec<f64>>,

    /// Derivative gains Kd, one per joint, comma-separated [N·s/m, N·m·s/rad]
    /// [default: the paper's 100,1.85,2,4,4]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "LIST",
        help_heading = "Control"
    )]
    pub kd: Option<Vec<f64>>,

    /// Natural frequency of the computed-torque baseline's critically damped
    /// error dynamics [rad/s] [default: 20]
    #[arg(long, value_name = "RAD_PER_S", help_heading = "Control")]
    pub wn: Option<f64>,

    /// Switching gains k of hierarchical_robust, one per joint [N, N·m]
    /// [default: 1.5 × the model's Coulomb friction: 3,0.03,0.03,0.03,0.03 on the ANAT]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "LIST",
        help_heading = "Control"
    )]
    pub robust_k: Option<Vec<f64>>,

    /// Boundary-layer widths φ of hierarchical_robust, one per joint [m/s, rad/s]
    /// [default: 0.002 on prismatic, 0.05 on revolute joints]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "LIST",
        help_heading = "Control"
    )]
    pub robust_phi: Option<Vec<f64>>,

    /// Workspace trajectory of the tool point [default: rectangle]
    #[arg(long, short = 't', value_name = "SHAPE", help_heading = "Trajectory")]
    pub trajectory: Option<TrajectoryKind>,

    /// Waypoint file for `--trajectory csv` (implies it): rows `t,x,y,z`
    /// (arrival time [s], tool position [m], base frame), optional header and
    /// `#` comments; each segment is rest-to-rest (quintic). The robot starts
    /// at the joint configuration reaching the first row.
    #[arg(long, value_name = "FILE", help_heading = "Trajectory")]
    pub csv: Option<PathBuf>,

    /// Number of laps of the trajectory, ≥ 1 [default: 2, or enough to cover
    /// --duration; 1 for a waypoint path that does not end at its start]
    #[arg(long, short = 'l', value_name = "N", value_parser = parse_laps, allow_negative_numbers = true, help_heading = "Trajectory")]
    pub laps: Option<u32>,

    /// Simulated time [s]; the tool holds the last point if it exceeds the
    /// trajectory [default: the trajectory's duration, 16 s for the default]
    #[arg(
        long,
        short = 'd',
        value_name = "SECONDS",
        allow_negative_numbers = true,
        help_heading = "Trajectory"
    )]
    pub duration: Option<f64>,

    /// Time per rectangle edge or line leg; a circle lap takes 4× this [s]
    /// [default: 2]
    #[arg(
        long,
        value_name = "SECONDS",
        allow_negative_numbers = true,
        help_heading = "Trajectory"
    )]
    pub edge_time: Option<f64>,

    /// Simulator preset [default: realistic]
    #[arg(long, short = 'p', value_name = "NAME", help_heading = "Simulation")]
    pub preset: Option<Preset>,

    /// Model mismatch [%]: the simulated plant's masses and inertias are
    /// (1 + mismatch/100) × the controllers' model; > −100 [default: 0]
    #[arg(
        long,
        short = 'm',
        value_name = "PERCENT",
        allow_negative_numbers = true,
        help_heading = "Simulation"
    )]
    pub mismatch: Option<f64>,

    /// Seed of the simulator's torque noise [default: 1]
    #[arg(long, value_name = "N", help_heading = "Simulation")]
    pub seed: Option<u64>,

    /// Control period [s]; a whole multiple of --plant-dt [default: 0.001, 1 kHz]
    #[arg(long, value_name = "SECONDS", help_heading = "Simulation")]
    pub control_dt: Option<f64>,

    /// Plant integration step (RK4) [s] [default: 0.0001, 10 kHz]
    #[arg(long, value_name = "SECONDS", help_heading = "Simulation")]
    pub plant_dt: Option<f64>,

    /// Locked position of the ANAT's tool pitch, joint 6 [rad] [default: 0,
    /// tool pointing down]
    #[arg(
        long,
        value_name = "RAD",
        allow_negative_numbers = true,
        help_heading = "Robot"
    )]
    pub q6: Option<f64>,

    /// Locked position of the ANAT's tool roll, joint 7 [rad] [default: 0]
    #[arg(
        long,
        value_name = "RAD",
        allow_negative_numbers = true,
        help_heading = "Robot"
    )]
    pub q7: Option<f64>,

    /// Use this URDF instead of the embedded ANAT (1–12 active joints after
    /// locking; --kp and --kd are then required)
    #[arg(long, value_name = "FILE", help_heading = "Robot")]
    pub urdf: Option<PathBuf>,

    /// Tool link of --urdf [default: the URDF's single leaf link]
    #[arg(long, value_name = "LINK", help_heading = "Robot")]
    pub tip: Option<String>,

    /// Lock a joint of --urdf at a position, `JOINT=VALUE` [rad or m];
    /// repeat or comma-separate for several
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "JOINT=VALUE",
        help_heading = "Robot"
    )]
    pub lock: Option<Vec<String>>,

    /// Rest posture: start of the built-in shapes and target of the IK's
    /// null-space term, one value per joint [m, rad]
    /// [default: ANAT 0,0.4,0.5,0.5,0.4; --urdf all zero]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "LIST",
        help_heading = "Robot"
    )]
    pub q_rest: Option<Vec<f64>>,

    /// Output folder for CSV files and plots (created if missing) [default: out]
    #[arg(long, short = 'o', value_name = "DIR", help_heading = "Output")]
    pub out: Option<PathBuf>,

    /// Write no plots (CSV and tables only)
    #[arg(long, help_heading = "Output")]
    #[serde(default)]
    pub no_plot: bool,
}

/// `controller = "a,b"` or `controller = ["a", "b"]` in a config file.
fn controllers_from_toml<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<Vec<ControllerKind>>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(String),
        Many(Vec<String>),
    }
    let names: Vec<String> = match OneOrMany::deserialize(d)? {
        OneOrMany::One(s) => s.split(',').map(|x| x.trim().to_string()).collect(),
        OneOrMany::Many(v) => v,
    };
    names
        .iter()
        .map(|n| {
            ControllerKind::from_str(n, false).map_err(|_| {
                let valid: Vec<String> = ControllerKind::value_variants()
                    .iter()
                    .filter_map(|v| v.to_possible_value().map(|p| p.get_name().to_string()))
                    .collect();
                serde::de::Error::custom(format!(
                    "unknown controller `{n}`; expected one of {}",
                    valid.join(", ")
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

fn parse_laps(s: &str) -> Result<u32, String> {
    let v: i64 = s
        .trim()
        .parse()
        .map_err(|_| format!("laps must be a whole number ≥ 1, got `{s}`"))?;
    if v < 1 {
        return Err(format!("laps must be ≥ 1, got {v}"));
    }
    u32::try_from(v).map_err(|_| format!("laps must be ≤ {}, got {v}", u32::MAX))
}

/// Read a TOML config file. Keys that are not experiment options (`levels` of
/// the sweep) are returned separately.
pub fn read_config(path: &Path) -> AppResult<(ExperimentArgs, toml::Table)> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        AppError::input(format!("cannot read config file `{}`: {e}", path.display()))
    })?;
    let mut table: toml::Table = text
        .parse()
        .map_err(|e| AppError::input(format!("config file `{}`: {e}", path.display())))?;
    let mut extra = toml::Table::new();
    for key in ["levels"] {
        if let Some(v) = table.remove(key) {
            extra.insert(key.to_string(), v);
        }
    }
    let mut args: ExperimentArgs = toml::Value::Table(table)
        .try_into()
        .map_err(|e| AppError::input(format!("config file `{}`: {e}", path.display())))?;
    let base = path.parent().unwrap_or(Path::new("."));
    for p in [&mut args.csv, &mut args.urdf, &mut args.out]
        .into_iter()
        .flatten()
    {
        if p.is_relative() {
            *p = base.join(&*p);
        }
    }
    Ok((args, extra))
}

impl ExperimentArgs {
    /// `self` where given, else `other`.
    pub fn or(self, other: ExperimentArgs) -> ExperimentArgs {
        ExperimentArgs {
            config: self.config.or(other.config),
            controller: self.controller.or(other.controller),
            kp: self.kp.or(other.kp),
            kd: self.kd.or(other.kd),
            wn: self.wn.or(other.wn),
            robust_k: self.robust_k.or(other.robust_k),
            robust_phi: self.robust_phi.or(other.robust_phi),
            trajectory: self.trajectory.or(other.trajectory),
            csv: self.csv.or(other.csv),
            laps: self.laps.or(other.laps),
            duration: self.duration.or(other.duration),
            edge_time: self.edge_time.or(other.edge_time),
            preset: self.preset.or(other.preset),
            mismatch: self.mismatch.or(other.mismatch),
            seed: self.seed.or(other.seed),
            control_dt: self.control_dt.or(other.control_dt),
            plant_dt: self.plant_dt.or(other.plant_dt),
            q6: self.q6.or(other.q6),
            q7: self.q7.or(other.q7),
            urdf: self.urdf.or(other.urdf),
            tip: self.tip.or(other.tip),
            lock: self.lock.or(other.lock),
            q_rest: self.q_rest.or(other.q_rest),
            out: self.out.or(other.out),
            no_plot: self.no_plot || other.no_plot,
        }
    }

    /// Merge with the `--config` file (if any) and resolve into [`Settings`].
    /// Returns the extra (non-experiment) keys of the file too.
    pub fn resolve(
        self,
        default_controllers: &[ControllerKind],
    ) -> AppResult<(Settings, toml::Table)> {
        let (args, extra) = match &self.config {
            Some(path) => {
                let (file, extra) = read_config(path)?;
                (self.or(file), extra)
            }
            None => (self, toml::Table::new()),
        };
        Ok((args.into_settings(default_controllers)?, extra))
    }

    fn into_settings(self, default_controllers: &[ControllerKind]) -> AppResult<Settings> {
        let mut controllers: Vec<ControllerKind> = Vec::new();
        for c in self
            .controller
            .unwrap_or_else(|| default_controllers.to_vec())
        {
            let add: &[ControllerKind] = if c == ControllerKind::All {
                &ALL_CONTROLLERS
            } else {
                std::slice::from_ref(&c)
            };
            for a in add {
                if !controllers.contains(a) {
                    controllers.push(*a);
                }
            }
        }
        if controllers.is_empty() {
            return Err(AppError::input("no controller given"));
        }

        let robot = match self.urdf {
            Some(path) => {
                if self.q6.is_some() || self.q7.is_some() {
                    return Err(AppError::input(
                        "--q6/--q7 lock the embedded ANAT's joints; with --urdf use --lock JOINT=VALUE",
                    ));
                }
                let mut locks = Vec::new();
                for l in self.lock.unwrap_or_default() {
                    let (j, v) = l.split_once('=').ok_or_else(|| {
                        AppError::input(format!("--lock `{l}`: expected JOINT=VALUE"))
                    })?;
                    let v: f64 = v.trim().parse().map_err(|_| {
                        AppError::input(format!("--lock `{l}`: `{v}` is not a number"))
                    })?;
                    locks.push((j.trim().to_string(), finite("--lock value", v)?));
                }
                RobotSpec::Urdf {
                    path,
                    tip: self.tip,
                    locks,
                }
            }
            None => {
                if self.tip.is_some() || self.lock.is_some() {
                    return Err(AppError::input("--tip and --lock need --urdf"));
                }
                RobotSpec::Anat {
                    q6: finite("--q6", self.q6.unwrap_or(0.0))?,
                    q7: finite("--q7", self.q7.unwrap_or(0.0))?,
                }
            }
        };

        let kind = match (self.trajectory, &self.csv) {
            (None, Some(_)) => TrajectoryKind::Csv,
            (Some(TrajectoryKind::Csv), None) => {
                return Err(AppError::input(
                    "--trajectory csv needs the waypoint file: --csv FILE",
                ))
            }
            (Some(k), Some(_)) if k != TrajectoryKind::Csv => {
                return Err(AppError::input(format!(
                    "--csv is given but --trajectory is `{}`",
                    k.to_possible_value()
                        .map(|v| v.get_name().to_string())
                        .unwrap_or_default()
                )))
            }
            (k, _) => k.unwrap_or(TrajectoryKind::Rectangle),
        };
        let trajectory = match kind {
            TrajectoryKind::Rectangle => TrajSpec::Rectangle,
            TrajectoryKind::Line => TrajSpec::Line,
            TrajectoryKind::Circle => TrajSpec::Circle,
            TrajectoryKind::Csv => {
                let path = self.csv.unwrap_or_default();
                let text = std::fs::read_to_string(&path).map_err(|e| {
                    AppError::input(format!(
                        "cannot read trajectory file `{}`: {e}",
                        path.display()
                    ))
                })?;
                TrajSpec::Csv { path, text }
            }
        };

        let edge_time = self.edge_time.unwrap_or(DEFAULT_EDGE_TIME);
        if !(edge_time.is_finite() && edge_time > 0.0) {
            return Err(AppError::input(format!(
                "--edge-time must be > 0 s, got {edge_time}"
            )));
        }
        if let Some(d) = self.duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(AppError::input(format!(
                    "--duration must be > 0 s, got {d}"
                )));
            }
        }
        if let Some(l) = self.laps {
            if l == 0 {
                return Err(AppError::input("laps must be ≥ 1, got 0"));
            }
        }

        let preset = self.preset.unwrap_or(Preset::Realistic);
        let mut sim = preset.config();
        let mismatch = self.mismatch.unwrap_or(0.0);
        if !(mismatch.is_finite() && mismatch > -100.0) {
            return Err(AppError::input(format!(
                "--mismatch must be > −100 %, got {mismatch} %"
            )));
        }
        sim.mismatch = mismatch / 100.0;
        if let Some(s) = self.seed {
            sim.seed = s;
        }
        if let Some(dt) = self.control_dt {
            sim.control_dt = positive("--control-dt", dt)?;
        }
        if let Some(dt) = self.plant_dt {
            sim.plant_dt = positive("--plant-dt", dt)?;
        }
        let ratio = sim.control_dt / sim.plant_dt;
        if ratio < 1.0 - 1e-9 || (ratio - ratio.round()).abs() > 1e-9 * ratio {
            return Err(AppError::input(format!(
                "--control-dt ({} s) must be a whole multiple of --plant-dt ({} s)",
                sim.control_dt, sim.plant_dt
            )));
        }

        let wn = positive("--wn", self.wn.unwrap_or(DEFAULT_WN))?;
        for (what, v) in [
            ("--kp", &self.kp),
            ("--kd", &self.kd),
            ("--robust-k", &self.robust_k),
            ("--robust-phi", &self.robust_phi),
            ("--q-rest", &self.q_rest),
        ] {
            if let Some(v) = v {
                for x in v {
                    finite(what, *x)?;
                }
            }
        }
        Ok(Settings {
            robot,
            controllers,
            trajectory,
            laps: self.laps,
            duration: self.duration,
            edge_time,
            preset,
            sim,
            kp: self.kp,
            kd: self.kd,
            wn,
            robust_k: self.robust_k,
            robust_phi: self.robust_phi,
            q_rest: self.q_rest,
            out: self.out.unwrap_or_else(|| PathBuf::from(DEFAULT_OUT)),
            plot: !self.no_plot,
        })
    }
}

fn finite(what: &str, v: f64) -> AppResult<f64> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(AppError::input(format!(
            "{what}: {v} is not a finite number"
        )))
    }
}

fn positive(what: &str, v: f64) -> AppResult<f64> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(AppError::input(format!("{what} must be > 0, got {v}")))
    }
}

/// Which robot model.
#[derive(Clone, Debug, PartialEq)]
pub enum RobotSpec {
    /// The embedded ANAT, joints 6 and 7 locked at `q6`, `q7` [rad].
    Anat {
        /// Tool pitch.
        q6: f64,
        /// Tool roll.
        q7: f64,
    },
    /// A URDF file.
    Urdf {
        /// The file.
        path: PathBuf,
        /// Tool link.
        tip: Option<String>,
        /// Locked joints.
        locks: Vec<(String, f64)>,
    },
}

impl RobotSpec {
    /// One line for the report.
    pub fn describe(&self) -> String {
        match self {
            Self::Anat { q6, q7 } => {
                format!("embedded ANAT, joints 1–5 active, q6 = {q6} rad, q7 = {q7} rad locked")
            }
            Self::Urdf { path, .. } => format!("URDF {}", path.display()),
        }
    }
}

/// The trajectory, as specified.
#[derive(Clone, Debug, PartialEq)]
pub enum TrajSpec {
    /// The paper's rectangle.
    Rectangle,
    /// There and back along −x.
    Line,
    /// Horizontal circle.
    Circle,
    /// Waypoints read from a file.
    Csv {
        /// The file (for messages).
        path: PathBuf,
        /// Its content.
        text: String,
    },
}

impl TrajSpec {
    /// Short name for the report.
    pub fn name(&self) -> String {
        match self {
            Self::Rectangle => "rectangle".into(),
            Self::Line => "line".into(),
            Self::Circle => "circle".into(),
            Self::Csv { path, .. } => format!("csv {}", path.display()),
        }
    }
}

/// Everything an experiment needs, resolved and range-checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// The robot.
    pub robot: RobotSpec,
    /// Control laws, in run order, without duplicates.
    pub controllers: Vec<ControllerKind>,
    /// The trajectory.
    pub trajectory: TrajSpec,
    /// Laps if given.
    pub laps: Option<u32>,
    /// Simulated time if given [s].
    pub duration: Option<f64>,
    /// Edge / leg time [s].
    pub edge_time: f64,
    /// The preset the simulator config started from.
    pub preset: Preset,
    /// Simulator config (mismatch, seed, rates applied).
    pub sim: SimConfig,
    /// Kp if given.
    pub kp: Option<Vec<f64>>,
    /// Kd if given.
    pub kd: Option<Vec<f64>>,
    /// Computed-torque natural frequency [rad/s].
    pub wn: f64,
    /// Robust gains if given.
    pub robust_k: Option<Vec<f64>>,
    /// Robust boundary layers if given.
    pub robust_phi: Option<Vec<f64>>,
    /// Rest posture if given.
    pub q_rest: Option<Vec<f64>>,
    /// Output folder.
    pub out: PathBuf,
    /// Write plots.
    pub plot: bool,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_paper_experiment() {
        let (s, _) = ExperimentArgs::default()
            .resolve(&DEFAULT_CONTROLLERS)
            .unwrap();
        assert_eq!(s.controllers, DEFAULT_CONTROLLERS.to_vec());
        assert_eq!(s.trajectory, TrajSpec::Rectangle);
        assert_eq!(s.sim, SimConfig::realistic());
        assert_eq!(s.robot, RobotSpec::Anat { q6: 0.0, q7: 0.0 });
        assert!(s.plot);
    }

    #[test]
    fn flags_override_the_file_and_all_expands() {
        let dir = std::env::temp_dir().join(format!("anat-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("c.toml");
        std::fs::write(
            &f,
            "laps = 3\npreset = \"ideal\"\ncontroller = [\"all\"]\nout = \"res\"\nmismatch = 20\nlevels = [0, 5]\n",
        )
        .unwrap();
        let args = ExperimentArgs {
            config: Some(f.clone()),
            laps: Some(1),
            ..Default::default()
        };
        let (s, extra) = args.resolve(&DEFAULT_CONTROLLERS).unwrap();
        assert_eq!(s.laps, Some(1));
        assert_eq!(s.preset, Preset::Ideal);
        assert_eq!(s.controllers.len(), 5);
        assert_eq!(s.out, dir.join("res"));
        assert!((s.sim.mismatch - 0.2).abs() < 1e-15);
        assert!(extra.contains_key("levels"));
        std::fs::write(&f, "controller = \"pd_gravity, slotine_li\"\n").unwrap();
        let (s, _) = ExperimentArgs {
            config: Some(f.clone()),
            ..Default::default()
        }
        .resolve(&DEFAULT_CONTROLLERS)
        .unwrap();
        assert_eq!(
            s.controllers,
            vec![ControllerKind::PdGravity, ControllerKind::SlotineLi]
        );
        std::fs::write(&f, "controller = [\"nope\"]\n").unwrap();
        let err = ExperimentArgs {
            config: Some(f.clone()),
            ..Default::default()
        }
        .resolve(&DEFAULT_CONTROLLERS)
        .unwrap_err();
        assert!(
            err.to_string().contains("unknown controller `nope`"),
            "{err}"
        );
        std::fs::write(&f, "lapz = 3\n").unwrap();
        let err = ExperimentArgs {
            config: Some(f),
            ..Default::default()
        }
        .resolve(&DEFAULT_CONTROLLERS)
        .unwrap_err();
        assert!(err.to_string().contains("lapz"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn laps_parser_rejects_zero_and_negative() {
        assert_eq!(parse_laps("3"), Ok(3));
        assert!(parse_laps("0").is_err());
        assert!(parse_laps("-1").unwrap_err().contains("≥ 1"));
        assert!(parse_laps("x").is_err());
    }
}
