//! Text tables for the terminal and CSV files for the results.

use crate::error::{AppError, AppResult};
use crate::experiment::{JointInfo, RunResult};
use std::fmt::Write as _;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

/// A plain text table: the first column left-aligned, the others right-aligned.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Column headers.
    pub headers: Vec<String>,
    /// Rows of cells.
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// A table with these headers.
    pub fn new<S: Into<String>>(headers: impl IntoIterator<Item = S>) -> Self {
        Self {
            headers: headers.into_iter().map(Into::into).collect(),
            rows: Vec::new(),
        }
    }

    /// Add a row.
    pub fn row(&mut self, cells: Vec<String>) {
        self.rows.push(cells);
    }

    /// Render with two spaces between columns and a rule under the header.
    pub fn render(&self) -> String {
        let ncol = self.headers.len();
        let width = |s: &str| s.chars().count();
        let mut w: Vec<usize> = self.headers.iter().map(|h| width(h)).collect();
        for r in &self.rows {
            for (j, c) in r.iter().enumerate().take(ncol) {
                w[j] = w[j].max(width(c));
            }
        }
        let mut out = String::new();
        let line = |cells: &[String], out: &mut String| {
            for (j, c) in cells.iter().enumerate().take(ncol) {
                let pad = w[j] - width(c);
                if j == 0 {
                    out.push_str(c);
                    out.push_str(&" ".repeat(pad));
                } else {
                    out.push_str("  ");
                    out.push_str(&" ".repeat(pad));
                    out.push_str(c);
                }
            }
            out.push('\n');
        };
        line(&self.headers, &mut out);
        let total: usize = w.iter().sum::<usize>() + 2 * ncol.saturating_sub(1);
        out.push_str(&"-".repeat(total));
        out.push('\n');
        for r in &self.rows {
            line(r, &mut out);
        }
        out
    }
}

/// A mismatch fraction as a percentage without float noise (0.1 → "10").
pub fn pct(fraction: f64) -> String {
    let v = (fraction * 100.0 * 1e6).round() / 1e6;
    format!("{v}")
}

/// A number with `sig` significant digits in fixed notation (no exponent for
/// the magnitudes met here).
pub fn num(v: f64, sig: usize) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs().log10().floor() as i32;
    let decimals = (sig as i32 - 1 - mag).clamp(0, 9) as usize;
    format!("{v:.decimals$}")
}

fn joint_label(i: usize) -> String {
    format!("q{}", i + 1)
}

/// The three tables of `simulate`: tracking, effort, timing.
pub fn simulate_tables(results: &[RunResult]) -> String {
    let Some(first) = results.first() else {
        return String::new();
    };
    let joints = &first.joints;
    let mut out = String::new();

    let mut h = vec![
        "controller".to_string(),
        "ws RMS [mm]".into(),
        "ws max [mm]".into(),
    ];
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("{} RMS [{}]", joint_label(i), j.err_unit().0));
    }
    let mut t = Table::new(h);
    for r in results {
        let mut row = vec![
            r.controller.to_string(),
            num(r.metrics.ws_rms * 1e3, 3),
            num(r.metrics.ws_max * 1e3, 3),
        ];
        for (i, j) in joints.iter().enumerate() {
            row.push(num(r.metrics.joint_rms[i] * j.err_unit().1, 3));
        }
        t.row(row);
    }
    let _ = writeln!(
        out,
        "Tracking (workspace error |x − x_d|, joint error q_d − q)"
    );
    out.push_str(&t.render());

    let mut h = vec!["controller".to_string()];
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("peak|τ{}| [{}]", i + 1, j.torque_unit()));
    }
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("TV τ{} [{}]", i + 1, j.torque_unit()));
    }
    let mut t = Table::new(h);
    for r in results {
        let mut row = vec![r.controller.to_string()];
        row.extend(r.metrics.peak_tau.iter().map(|v| num(*v, 3)));
        row.extend(r.metrics.tau_tv.iter().map(|v| num(*v, 3)));
        t.row(row);
    }
    let _ = writeln!(
        out,
        "\nEffort (peak torque; total variation Σ|τ_k − τ_k−1| measures chattering)"
    );
    out.push_str(&t.render());

    let mut t = Table::new([
        "controller",
        "step mean [µs]",
        "median",
        "max",
        "update mean [µs]",
        "median",
        "max",
        "run wall [s]",
    ]);
    for r in results {
        let tm = &r.timing;
        t.row(vec![
            r.controller.to_string(),
            num(tm.step_mean_us, 3),
            num(tm.step_median_us, 3),
            num(tm.step_max_us, 3),
            num(tm.update_mean_us, 3),
            num(tm.update_median_us, 3),
            num(tm.update_max_us, 3),
            num(tm.wall_s, 3),
        ]);
    }
    let _ = writeln!(
        out,
        "\nTiming per control period (step = IK + sensing + control law + direct kinematics + plant RK4; update = control law alone)"
    );
    out.push_str(&t.render());
    out
}

fn create(path: &Path) -> AppResult<BufWriter<std::fs::File>> {
    std::fs::File::create(path)
        .map(|f| BufWriter::with_capacity(1 << 16, f))
        .map_err(|e| AppError::runtime(format!("cannot write `{}`: {e}", path.display())))
}

fn io_err(path: PathBuf) -> impl Fn(std::io::Error) -> AppError {
    move |e| AppError::runtime(format!("writing `{}`: {e}", path.display()))
}

/// Header of the per-run CSV: `t_s`, q, q_d, x, x_d, τ with SI units.
pub fn run_csv_header(joints: &[JointInfo]) -> Vec<String> {
    let mut h = vec!["t_s".to_string()];
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("q{}_{}", i + 1, j.unit()));
    }
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("q{}_d_{}", i + 1, j.unit()));
    }
    for a in ["x", "y", "z"] {
        h.push(format!("{a}_m"));
    }
    for a in ["x", "y", "z"] {
        h.push(format!("{a}_d_m"));
    }
    for (i, j) in joints.iter().enumerate() {
        h.push(format!("tau{}_{}", i + 1, j.torque_unit_ascii()));
    }
    h
}

/// File name of one run's time series.
pub fn run_csv_name(controller: &str) -> String {
    format!("{controller}.csv")
}

/// File name of the metrics table.
pub const SUMMARY_CSV: &str = "summary.csv";

/// Write one run's time series to `dir/<controller>.csv`.
pub fn write_run_csv(r: &RunResult, dir: &Path) -> AppResult<PathBuf> {
    let path = dir.join(run_csv_name(r.controller));
    let mut w = create(&path)?;
    let err = io_err(path.clone());
    let n = r.dof();
    writeln!(w, "{}", run_csv_header(&r.joints).join(",")).map_err(&err)?;
    let mut line = String::with_capacity(512);
    for k in 0..r.len() {
        line.clear();
        let _ = write!(line, "{:.6}", r.t[k]);
        for v in r.q[k * n..(k + 1) * n]
            .iter()
            .chain(&r.q_d[k * n..(k + 1) * n])
            .chain(&r.x[k])
            .chain(&r.x_d[k])
            .chain(&r.tau[k * n..(k + 1) * n])
        {
            let _ = write!(line, ",{v:e}");
        }
        line.push('\n');
        w.write_all(line.as_bytes()).map_err(&err)?;
    }
    w.flush().map_err(&err)?;
    Ok(path)
}

/// Write the metrics of every run to `dir/summary.csv` (SI units).
pub fn write_summary_csv(results: &[RunResult], dir: &Path) -> AppResult<PathBuf> {
    let path = dir.join(SUMMARY_CSV);
    let mut w = create(&path)?;
    let err = io_err(path.clone());
    let Some(first) = results.first() else {
        return Ok(path);
    };
    let mut h = vec![
        "controller".to_string(),
        "mismatch_pct".into(),
        "ws_rms_m".into(),
        "ws_max_m".into(),
    ];
    let per = |prefix: &str, unit: &dyn Fn(&JointInfo) -> &'static str| -> Vec<String> {
        first
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| format!("{prefix}{}_{}", i + 1, unit(j)))
            .collect()
    };
    h.extend(per("rms_q", &|j| j.unit()));
    h.extend(per("max_q", &|j| j.unit()));
    h.extend(per("peak_tau", &|j| j.torque_unit_ascii()));
    h.extend(per("tv_tau", &|j| j.torque_unit_ascii()));
    h.extend(
        [
            "ik_max_error_m",
            "steps",
            "step_mean_us",
            "step_median_us",
            "step_max_us",
            "update_mean_us",
            "update_median_us",
            "update_max_us",
            "wall_s",
        ]
        .map(String::from),
    );
    writeln!(w, "{}", h.join(",")).map_err(&err)?;
    for r in results {
        let m = &r.metrics;
        let mut cells = vec![
            r.controller.to_string(),
            pct(r.mismatch),
            format!("{:e}", m.ws_rms),
            format!("{:e}", m.ws_max),
        ];
        for v in m
            .joint_rms
            .iter()
            .chain(&m.joint_max)
            .chain(&m.peak_tau)
            .chain(&m.tau_tv)
        {
            cells.push(format!("{v:e}"));
        }
        let tm = &r.timing;
        cells.push(format!("{:e}", m.ik_max_error));
        cells.push(m.steps.to_string());
        for v in [
            tm.step_mean_us,
            tm.step_median_us,
            tm.step_max_us,
            tm.update_mean_us,
            tm.update_median_us,
            tm.update_max_us,
            tm.wall_s,
        ] {
            cells.push(format!("{v:.3}"));
        }
        writeln!(w, "{}", cells.join(",")).map_err(&err)?;
    }
    w.flush().map_err(&err)?;
    Ok(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_keep_significant_digits() {
        assert_eq!(num(0.012345, 3), "0.0123");
        assert_eq!(num(123.456, 3), "123");
        assert_eq!(num(1.5, 3), "1.50");
        assert_eq!(num(0.0, 3), "0");
        assert_eq!(pct(0.1), "10");
        assert_eq!(pct(0.125), "12.5");
    }

    #[test]
    fn table_aligns_columns() {
        let mut t = Table::new(["a", "µs"]);
        t.row(vec!["long name".into(), "1".into()]);
        let s = t.render();
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines[0].chars().count(), lines[2].chars().count());
        assert!(lines[2].ends_with(" 1"));
    }
}
