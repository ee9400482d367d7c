//! `anat sweep`: the experiment at several levels of model mismatch (plant
//! masses and inertias heavier than the controllers' model) for every control
//! law, all runs in parallel, with a progress bar.

use crate::config::{ExperimentArgs, Settings, ALL_CONTROLLERS};
use crate::error::{AppError, AppResult};
use crate::experiment::{self, with_model, DofTask, RunResult};
use crate::output;
use crate::plot::{self, SweepSeries};
use crate::report::{num, Table};
use crate::simulate::{context, fault_cell, print_header};
use anat_core::Model;
use clap::Args;
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use std::fmt::Write as _;
use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::Instant;

/// Default mismatch levels [fraction].
pub const DEFAULT_LEVELS: [f64; 6] = [0.0, 0.1, 0.2, 0.3, 0.4, 0.5];

/// File name of the sweep's table.
const SWEEP_CSV: &str = "sweep.csv";

/// Options of `sweep`.
#[derive(Args, Debug, Clone, Default, PartialEq)]
pub struct SweepArgs {
    /// Mismatch levels to run [fraction, as --mismatch], comma-separated, each
    /// above −1. The config file key is `levels = [0, 0.1, 0.2]`
    /// [default: 0,0.1,0.2,0.3,0.4,0.5]
    #[arg(
        long,
        value_delimiter = ',',
        allow_hyphen_values = true,
        value_name = "FRACTION,...",
        help_heading = "Sweep"
    )]
    pub levels: Option<Vec<f64>>,

    /// The experiment (as for `simulate`; --mismatch is replaced by --levels).
    #[command(flatten)]
    pub exp: ExperimentArgs,
}

pub(crate) fn levels_from_toml(v: &toml::Value) -> AppResult<Vec<f64>> {
    let bad = || AppError::input("config key `levels` must be an array of numbers [fraction]");
    v.as_array()
        .ok_or_else(bad)?
        .iter()
        .map(|x| {
            x.as_float()
                .or_else(|| x.as_integer().map(|i| i as f64))
                .ok_or_else(bad)
        })
        .collect()
}

/// Run the command.
pub fn main(args: SweepArgs) -> AppResult<()> {
    let t0 = Instant::now();
    if args.exp.sim.mismatch.is_some() {
        return Err(AppError::input(
            "`sweep` sets the mismatch itself: give the levels with --levels instead of --mismatch",
        ));
    }
    let (settings, extra) = args.exp.resolve(&ALL_CONTROLLERS)?;
    let levels = match (args.levels, extra.get("levels")) {
        (Some(l), _) => l,
        (None, Some(v)) => levels_from_toml(v)?,
        (None, None) => DEFAULT_LEVELS.to_vec(),
    };
    if levels.is_empty() {
        return Err(AppError::input("--levels is empty"));
    }
    if let Some(l) = levels.iter().find(|l| !(l.is_finite() && **l > -1.0)) {
        return Err(AppError::input(format!(
            "mismatch level {l} is out of range: each must be a fraction > −1"
        )));
    }
    with_model(
        &settings.robot,
        Sweep {
            s: &settings,
            levels: &levels,
            t0,
        },
    )
}

struct Sweep<'a> {
    s: &'a Settings,
    levels: &'a [f64],
    t0: Instant,
}

type Cell = (f64, &'static str, AppResult<RunResult>);

impl DofTask for Sweep<'_> {
    type Output = ();

    fn run<const N: usize>(self, model: Model<N>) -> AppResult<()> {
        let s = self.s;
        let plan = experiment::plan(model, s)?;
        print_header(s, &plan, "sweep");
        let out = &s.out;
        let mut planned = vec![SWEEP_CSV.to_string()];
        if s.plot {
            planned.extend(plot::sweep_file_names());
        }
        // Refuse before the sweep, not after, if --out is not ours to write.
        output::check(out, &planned)?;
        let jobs: Vec<(f64, anat_core::Law)> = self
            .levels
            .iter()
            .flat_map(|&l| s.controllers.iter().map(move |&c| (l, c)))
            .collect();
        println!(
            "sweep: {} mismatch levels × {} controllers = {} runs",
            self.levels.len(),
            s.controllers.len(),
            jobs.len()
        );
        let total = (jobs.len() * plan.steps) as u64;
        let pb = if std::io::stdout().is_terminal() {
            let pb = ProgressBar::new(total);
            pb.set_style(
                ProgressStyle::with_template(
                    "{spinner} [{elapsed_precise}] {wide_bar} {percent:>3}% control periods, ETA {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar()),
            );
            pb
        } else {
            ProgressBar::hidden()
        };
        let t_sim = Instant::now();
        let cells: Vec<Cell> = jobs
            .par_iter()
            .map(|&(level, kind)| {
                let mut cfg = s.sim;
                cfg.mismatch = level;
                (
                    level,
                    kind.name(),
                    experiment::run(&plan, kind, cfg, false, Some(&pb)),
                )
            })
            .collect();
        pb.finish_and_clear();
        let sim_wall = t_sim.elapsed().as_secs_f64();

        let tables = sweep_tables(&cells, self.levels, &s.controllers);
        print!("\n{tables}");
        let _ = std::io::stdout().flush();
        let failed: Vec<&AppError> = cells.iter().filter_map(|c| c.2.as_ref().err()).collect();
        for e in &failed {
            eprintln!("error: {e}");
        }
        println!(
            "\nsweep: {} runs in {sim_wall:.2} s wall ({} threads)",
            cells.len(),
            rayon::current_num_threads()
        );

        let claim = output::claim(out, "sweep", &planned)?;
        let mut files = vec![write_sweep_csv(&cells, &plan.joints, out)?];
        if s.plot {
            let series: Vec<SweepSeries> = s
                .controllers
                .iter()
                .map(|c| SweepSeries {
                    controller: c.name(),
                    points: cells
                        .iter()
                        .filter(|x| x.1 == c.name())
                        .filter_map(|x| x.2.as_ref().ok().map(|r| (x.0 * 100.0, r.metrics.ws_rms)))
                        .collect(),
                })
                .collect();
            files.extend(plot::plot_sweep(&series, out, &context(s, None))?);
        }
        claim.finish(&files)?;
        let names: Vec<String> = files
            .iter()
            .filter_map(|f| f.file_name().map(|n| n.to_string_lossy().into_owned()))
            .collect();
        println!("wrote {} to {}", names.join(", "), out.display());
        println!("wall time: total {:.2} s", self.t0.elapsed().as_secs_f64());
        if failed.is_empty() {
            Ok(())
        } else {
            Err(AppError::runtime(format!(
                "{} of {} sweep runs failed (marked `fault` in the table)",
                failed.len(),
                cells.len()
            )))
        }
    }
}

fn sweep_tables(cells: &[Cell], levels: &[f64], controllers: &[anat_core::Law]) -> String {
    let mut out = String::new();
    for (title, pick) in [
        (
            "Workspace RMS error [mm] by plant mismatch",
            (|r: &RunResult| r.metrics.ws_rms) as fn(&RunResult) -> f64,
        ),
        (
            "Workspace max error [mm] by plant mismatch",
            |r: &RunResult| r.metrics.ws_max,
        ),
    ] {
        let mut h = vec!["controller".to_string()];
        h.extend(
            levels
                .iter()
                .map(|l| format!("{} %", crate::report::pct(*l))),
        );
        let mut t = Table::new(h);
        for c in controllers {
            let mut row = vec![c.name().to_string()];
            for l in levels {
                let cell = cells
                    .iter()
                    .find(|x| x.0 == *l && x.1 == c.name())
                    .map(|x| match &x.2 {
                        Ok(r) => num(pick(r) * 1e3, 3),
                        Err(e) => fault_cell(e),
                    })
                    .unwrap_or_default();
                row.push(cell);
            }
            t.row(row);
        }
        let _ = writeln!(out, "{title}");
        out.push_str(&t.render());
        out.push('\n');
    }
    out
}

fn write_sweep_csv(
    cells: &[Cell],
    joints: &[experiment::JointInfo],
    dir: &std::path::Path,
) -> AppResult<PathBuf> {
    let path = dir.join(SWEEP_CSV);
    let mut text = String::new();
    let mut h: Vec<String> = [
        "controller",
        "mismatch_pct",
        "status",
        "ws_rms_m",
        "ws_max_m",
    ]
    .map(String::from)
    .to_vec();
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("rms_q{}_{}", i + 1, j.unit()));
    }
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("peak_tau{}_{}", i + 1, j.torque_unit_ascii()));
    }
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("tv_tau{}_{}", i + 1, j.torque_unit_ascii()));
    }
    h.push("message".into());
    let _ = writeln!(text, "{}", h.join(","));
    for (level, name, res) in cells {
        match res {
            Ok(r) => {
                let m = &r.metrics;
                let mut row = vec![
                    name.to_string(),
                    crate::report::pct(*level),
                    "ok".into(),
                    format!("{:e}", m.ws_rms),
                    format!("{:e}", m.ws_max),
                ];
                row.extend(
                    m.joint_rms
                        .iter()
                        .chain(&m.peak_tau)
                        .chain(&m.tau_tv)
                        .map(|v| format!("{v:e}")),
                );
                row.push(String::new());
                let _ = writeln!(text, "{}", row.join(","));
            }
            Err(e) => {
                let mut row = vec![name.to_string(), crate::report::pct(*level), "fault".into()];
                row.extend(std::iter::repeat_n(String::new(), 2 + 3 * joints.len()));
                row.push(format!("\"{}\"", e.to_string().replace('"', "'")));
                let _ = writeln!(text, "{}", row.join(","));
            }
        }
    }
    std::fs::write(&path, text)
        .map_err(|e| AppError::runtime(format!("cannot write `{}`: {e}", path.display())))?;
    Ok(path)
}
