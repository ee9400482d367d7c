//! Data processing: from logged (encoder-quantised) positions and commanded
//! torques to filtered `q, q̇, q̈, τ` samples — averaging over the excitation's
//! periods, zero-phase (forward-backward) Butterworth low-pass filtering,
//! central-difference differentiation and decimation.

use crate::error::{IdentError, Result};
use nalgebra::DMatrix;

/// A logged run: one row per control period.
#[derive(Clone, Debug, PartialEq)]
pub struct Log {
    /// Sample period \[s\].
    pub dt: f64,
    /// Measured joint positions (samples × joints) \[rad or m\].
    pub q: DMatrix<f64>,
    /// Commanded joint torques (samples × joints) \[N·m or N\], `tau[k]` held
    /// from sample k to k + 1.
    pub tau: DMatrix<f64>,
}

impl Log {
    /// Check shapes (against `dof` joints) and that every value is finite.
    pub fn validate(&self, dof: usize) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(IdentError::Config {
                what: "log dt",
                value: self.dt,
                expected: "finite and > 0 s",
            });
        }
        for (what, m) in [("q", &self.q), ("tau", &self.tau)] {
            if m.ncols() != dof {
                return Err(IdentError::Shape {
                    what,
                    got: m.ncols(),
                    expected: dof,
                    unit: "columns (one per joint)",
                });
            }
        }
        if self.q.nrows() != self.tau.nrows() {
            return Err(IdentError::Shape {
                what: "tau",
                got: self.tau.nrows(),
                expected: self.q.nrows(),
                unit: "rows (as many as q)",
            });
        }
        for (signal, m) in [("q", &self.q), ("tau", &self.tau)] {
            for r in 0..m.nrows() {
                for c in 0..m.ncols() {
                    let value = m[(r, c)];
                    if !value.is_finite() {
                        return Err(IdentError::NonFinite {
                            signal,
                            row: r + 1,
                            joint: c + 1,
                            value,
                        });
                    }
                }
            }
        }
        Ok(())
    }
}

/// Settings of [`process`].
#[derive(Clone, Debug, PartialEq)]
pub struct ProcessConfig {
    /// Cut-off of the Butterworth low-pass \[Hz\] (applied forward and backward:
    /// zero phase, −6 dB at the cut-off).
    pub cutoff_hz: f64,
    /// Order of the filter (even).
    pub order: usize,
    /// Keep every `decimate`-th sample after filtering.
    pub decimate: usize,
    /// Excitation period \[s\]: when set, whole periods are averaged sample by
    /// sample before filtering (reduces noise and quantisation; the average is
    /// periodic, so the filter and the differences wrap around without edge
    /// effects). The period must be a whole number of samples.
    pub period: Option<f64>,
    /// Whole periods skipped at the start (transient) when averaging.
    pub skip_periods: usize,
    /// Torque is zero-order held (`tau[k]` applied over `[t_k, t_k+1)`): use
    /// `(tau[k−1] + tau[k]) / 2` as the torque at `t_k`, removing the half-period
    /// delay of the hold.
    pub zoh_torque: bool,
    /// Without averaging: samples dropped at each end after filtering (edge
    /// transients of the filter and of the differences).
    pub trim: usize,
}

impl Default for ProcessConfig {
    fn default() -> Self {
        Self {
            cutoff_hz: 20.0,
            order: 4,
            decimate: 10,
            period: None,
            skip_periods: 0,
            zoh_torque: true,
            trim: 200,
        }
    }
}

/// Processed samples (rows), ready for the regressor.
#[derive(Clone, Debug, PartialEq)]
pub struct Processed {
    /// Time of each row \[s\] (within one period when averaged).
    pub t: Vec<f64>,
    /// Positions.
    pub q: DMatrix<f64>,
    /// Velocities.
    pub qd: DMatrix<f64>,
    /// Accelerations.
    pub qdd: DMatrix<f64>,
    /// Torques.
    pub tau: DMatrix<f64>,
}

impl Processed {
    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }
    /// True without rows.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }
}

/// One biquad of a cascade, direct form II transposed.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    /// Filter `x` in place, starting from the steady state of `x[0]` (unit DC
    /// gain), so a constant signal passes unchanged.
    fn run(&self, x: &mut [f64]) {
        let Some(&x0) = x.first() else { return };
        let [b0, b1, b2] = self.b;
        let [a1, a2] = self.a;
        let mut z2 = (b2 - a2) * x0;
        let mut z1 = (b1 - a1) * x0 + z2;
        for v in x.iter_mut() {
            let xin = *v;
            let y = b0 * xin + z1;
            z1 = b1 * xin - a1 * y + z2;
            z2 = b2 * xin - a2 * y;
            *v = y;
        }
    }
}

/// A digital Butterworth low-pass of even order: bilinear transform with
/// pre-warped cut-off, as a cascade of biquads.
#[derive(Clone, Debug, PartialEq)]
pub struct Butterworth {
    sections: Vec<Biquad>,
}

impl Butterworth {
    /// Low-pass of `order` (even, ≥ 2) with cut-off `fc` \[Hz\] at sample rate
    /// `fs` \[Hz\] (`fc < fs / 2`).
    pub fn lowpass(order: usize, fc: f64, fs: f64) -> Result<Self> {
        if order < 2 || !order.is_multiple_of(2) {
            return Err(IdentError::Config {
                what: "filter order",
                value: order as f64,
                expected: "even and >= 2",
            });
        }
        if !(fc > 0.0 && fs.is_finite() && fc < 0.5 * fs) {
            return Err(IdentError::Config {
                what: "cutoff_hz",
                value: fc,
                expected: "> 0 and below the Nyquist frequency",
            });
        }
        let k = (std::f64::consts::PI * fc / fs).tan();
        let sections = (0..order / 2)
            .map(|i| {
                let q = 1.0
                    / (2.0
                        * ((2 * i + 1) as f64 * std::f64::consts::PI / (2 * order) as f64).sin());
                let norm = 1.0 / (1.0 + k / q + k * k);
                let b0 = k * k * norm;
                Biquad {
                    b: [b0, 2.0 * b0, b0],
                    a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
                }
            })
            .collect();
        Ok(Self { sections })
    }

    /// Forward-backward filtering of `x` (zero phase), with `pad` samples of
    /// odd reflection at both ends to settle the filter.
    pub fn filtfilt(&self, x: &[f64], pad: usize) -> Vec<f64> {
        let n = x.len();
        if n < 2 {
            return x.to_vec();
        }
        let pad = pad.min(n - 1);
        let mut y = Vec::with_capacity(n + 2 * pad);
        y.extend((1..=pad).rev().map(|k| 2.0 * x[0] - x[k]));
        y.extend_from_slice(x);
        y.extend((1..=pad).map(|k| 2.0 * x[n - 1] - x[n - 1 - k]));
        self.pass_both(&mut y);
        y[pad..pad + n].to_vec()
    }

    /// Forward-backward filtering of one period of a periodic signal: the
    /// signal is repeated on both sides, so there are no edges.
    pub fn filtfilt_periodic(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        let reps = 3;
        let mut y: Vec<f64> = (0..(2 * reps + 1) * n).map(|k| x[k % n]).collect();
        self.pass_both(&mut y);
        y[reps * n..(reps + 1) * n].to_vec()
    }

    fn pass_both(&self, y: &mut [f64]) {
        for s in &self.sections {
            s.run(y);
        }
        y.reverse();
        for s in &self.sections {
            s.run(y);
        }
        y.reverse();
    }
}

/// Process a log into regressor-ready samples (see [`ProcessConfig`]).
pub fn process(log: &Log, cfg: &ProcessConfig) -> Result<Processed> {
    let dof = log.q.ncols();
    log.validate(dof)?;
    if cfg.decimate == 0 {
        return Err(IdentError::Config {
            what: "decimate",
            value: 0.0,
            expected: ">= 1",
        });
    }
    let dt = log.dt;
    let filter = Butterworth::lowpass(cfg.order, cfg.cutoff_hz, 1.0 / dt)?;
    let n = log.q.nrows();
    let tau_at = |k: usize, j: usize| {
        if cfg.zoh_torque && k > 0 {
            0.5 * (log.tau[(k - 1, j)] + log.tau[(k, j)])
        } else {
            log.tau[(k, j)]
        }
    };
    let (len, periodic, start, signals) = match cfg.period {
        Some(period) => {
            let p = (period / dt).round();
            if !(p >= 3.0 && ((period / dt) - p).abs() <= 1e-6 * p) {
                return Err(IdentError::Config {
                    what: "period",
                    value: period,
                    expected: "a whole number (>= 3) of log samples",
                });
            }
            let p = p as usize;
            let whole = n / p;
            if whole <= cfg.skip_periods {
                return Err(IdentError::Shape {
                    what: "log length",
                    got: n,
                    expected: (cfg.skip_periods + 1) * p,
                    unit: "samples (at least one whole period after the skipped ones)",
                });
            }
            let periods = whole - cfg.skip_periods;
            let avg = |f: &dyn Fn(usize, usize) -> f64, j: usize| -> Vec<f64> {
                (0..p)
                    .map(|k| {
                        (cfg.skip_periods..whole)
                            .map(|r| f(r * p + k, j))
                            .sum::<f64>()
                            / periods as f64
                    })
                    .collect()
            };
            let mut sig = Vec::with_capacity(dof);
            for j in 0..dof {
                let q = avg(&|k, j| log.q[(k, j)], j);
                // The held torque of each period's first sample takes its
                // predecessor from the previous period of the log.
                let tau = avg(&tau_at, j);
                sig.push((filter.filtfilt_periodic(&q), filter.filtfilt_periodic(&tau)));
            }
            (p, true, 0, sig)
        }
        None => {
            let mut sig = Vec::with_capacity(dof);
            let pad = (3.0 / (cfg.cutoff_hz * dt)).ceil() as usize;
            for j in 0..dof {
                let q: Vec<f64> = (0..n).map(|k| log.q[(k, j)]).collect();
                let tau: Vec<f64> = (0..n).map(|k| tau_at(k, j)).collect();
                sig.push((filter.filtfilt(&q, pad), filter.filtfilt(&tau, pad)));
            }
            let trim = cfg.trim.max(1);
            if n <= 2 * trim + 1 {
                return Err(IdentError::Shape {
                    what: "log length",
                    got: n,
                    expected: 2 * trim + 2,
                    unit: "samples (more than twice the trim)",
                });
            }
            (n - trim, false, trim, sig)
        }
    };
    let rows: Vec<usize> = (start..len).step_by(cfg.decimate).collect();
    let mut out = Processed {
        t: rows.iter().map(|&k| k as f64 * dt).collect(),
        q: DMatrix::zeros(rows.len(), dof),
        qd: DMatrix::zeros(rows.len(), dof),
        qdd: DMatrix::zeros(rows.len(), dof),
        tau: DMatrix::zeros(rows.len(), dof),
    };
    let p = if periodic { len } else { n };
    for (j, (q, tau)) in signals.iter().enumerate() {
        for (r, &k) in rows.iter().enumerate() {
            let (km, kp) = if periodic {
                ((k + p - 1) % p, (k + 1) % p)
            } else {
                (k - 1, k + 1)
            };
            out.q[(r, j)] = q[k];
            out.qd[(r, j)] = (q[kp] - q[km]) / (2.0 * dt);
            out.qdd[(r, j)] = (q[kp] - 2.0 * q[k] + q[km]) / (dt * dt);
            out.tau[(r, j)] = tau[k];
        }
    }
    Ok(out)
}
