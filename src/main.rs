//! `anat`: the control binary. Without a subcommand it runs `simulate`, the
//! paper's experiment on the simulated ANAT; `sweep` varies the model mismatch;
//! `stability` linearises the sampled closed loop along the trajectory.
//! Each subcommand lives in its own module; new ones (the hardware loop, the
//! MCU emulator) add a variant to [`Command`] and a file next to these.

mod config;
mod error;
mod experiment;
mod hw_cli;
mod identify;
mod identify_hw;
mod layout;
mod output;
mod plot;
mod png;
mod report;
mod simulate;
mod stability;
mod sweep;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

const AFTER_HELP: &str = "\
Without a subcommand, `anat` runs `simulate` with the options above. Defaults
reproduce the paper's experiment: the embedded ANAT (joints 1–5 active, 6 and 7
locked at 0), the 0.10 m × 0.08 m rectangle, two laps (16 s), the paper's gains,
the `realistic` simulator preset, for the hierarchical law and the baselines.

Output (in --out): <controller>.csv per law (t_s, q, q_d, x, x_d, τ; SI units in
the column names), summary.csv (the tables' metrics, SI), and unless --no-plot
<controller>_joints, <controller>_joint_errors, <controller>_workspace (paper
Figs. 5–7) and comparison, each as .png and .svg.

anat owns what it writes: .anat-manifest in --out lists each command's files,
and the next run of that command removes them before writing, so --out never
mixes two runs. Files anat did not write are left untouched (with a warning);
a run that would overwrite one stops with exit code 2 before writing anything.

Exit codes: 0 success; 2 bad input (an --out file anat would overwrite but did
not write, too) or a plan rejected before running (unreachable target, joint
position/velocity/torque limit); 1 runtime fault.";

const SWEEP_AFTER_HELP: &str = "\
Output (in --out): sweep.csv (one row per run: controller, level, seed, gain
factor, trajectory; SI units) and unless --no-plot sweep.png/svg (the first
seed, gain and trajectory). A sweep replaces the files of the previous
sweep in the same folder (listed in .anat-manifest) and leaves `simulate`'s and
any other files alone; it stops with exit code 2 rather than overwrite a file
anat did not write.";

/// Hierarchical sliding-mode control of the ANAT redundant arm: simulated
/// experiment, baselines, mismatch sweep.
#[derive(Parser, Debug)]
#[command(
    name = "anat",
    version,
    about,
    after_help = AFTER_HELP,
    args_conflicts_with_subcommands = true,
    max_term_width = 100
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,

    #[command(flatten)]
    simulate: simulate::SimulateArgs,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the experiment in simulation for each control law: table, CSV,
    /// plots (the default command).
    #[command(after_help = AFTER_HELP)]
    Simulate(simulate::SimulateArgs),
    /// Run the experiment at several model mismatches (0–50 % by default) for
    /// every control law in parallel; prints the error table, writes
    /// sweep.csv (and sweep.png/svg).
    #[command(after_help = SWEEP_AFTER_HELP)]
    Sweep(sweep::SweepArgs),
    /// Run the experiment on the robot: the fixed-rate loop over the motor
    /// nodes' serial port (or `anat mcu-sim`'s pty), telemetry CSV, statistics.
    Run(hw_cli::RunArgs),
    /// Emulate the ATmega16 motor nodes and the ANAT plant on a
    /// pseudo-terminal (prints `pty: PATH` first).
    McuSim(hw_cli::McuSimArgs),
    /// Identify the robot's dynamic parameters from its own motion: run an
    /// excitation on the simulated plant or through the hardware loop
    /// (--port), or read a log (--from); write
    /// the identified model as URDF, the base-parameter table, the data and
    /// a validation on a held-out run.
    #[command(after_help = identify::AFTER_HELP)]
    Identify(identify::IdentifyArgs),
    /// Linearise the sampled closed loop along the trajectory for each law
    /// and mismatch level: spectral radius and continuous poles over time,
    /// the worst point, the largest stable control period and gain scaling;
    /// writes stability.csv, stability_summary.csv (and stability.png/svg).
    #[command(after_help = stability::AFTER_HELP)]
    Stability(stability::StabilityArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => simulate::main(cli.simulate),
        Some(Command::Simulate(args)) => simulate::main(args),
        Some(Command::Sweep(args)) => sweep::main(args),
        Some(Command::Run(args)) => return hw_cli::run_hardware(args),
        Some(Command::McuSim(args)) => return hw_cli::run_mcu_sim(args),
        Some(Command::Identify(args)) => identify::main(args),
        Some(Command::Stability(args)) => stability::main(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_consistent() {
        Cli::command().debug_assert();
    }

    #[test]
    fn no_subcommand_means_simulate() {
        let cli = Cli::try_parse_from(["anat", "--laps", "1", "-c", "hierarchical"]).unwrap();
        assert!(cli.command.is_none());
        assert_eq!(cli.simulate.exp.traj.laps, Some(1));
        let cli = Cli::try_parse_from(["anat", "sweep", "--levels", "0,0.25"]).unwrap();
        match cli.command {
            Some(Command::Sweep(a)) => assert_eq!(a.levels, Some(vec![0.0, 0.25])),
            other => panic!("{other:?}"),
        }
        assert!(Cli::try_parse_from(["anat", "--laps", "-1"]).is_err());
        assert!(Cli::try_parse_from(["anat", "-c", "nope"]).is_err());
    }
}
