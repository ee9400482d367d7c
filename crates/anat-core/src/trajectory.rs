//! Workspace trajectories of the tool point: every segment is rest-to-rest with
//! quintic time scaling, so position, velocity and acceleration are analytic and
//! continuous (velocity and acceleration are zero at each waypoint).

use crate::error::{Error, Result};
use nalgebra::Vector3;

/// Largest number of waypoints a [`Polyline`] holds.
pub const MAX_WAYPOINTS: usize = 256;

/// Desired tool position and its derivatives at one instant, base frame, SI.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WorkspaceSample {
    /// Position x_d \[m\].
    pub x: Vector3<f64>,
    /// Velocity ẋ_d \[m/s\].
    pub xd: Vector3<f64>,
    /// Acceleration ẍ_d \[m/s²\].
    pub xdd: Vector3<f64>,
}

/// A desired workspace trajectory.
pub trait Trajectory {
    /// Total duration \[s\]; `sample` holds the final point after it.
    fn duration(&self) -> f64;
    /// The desired sample at time `t` \[s\] (clamped to `[0, duration]`).
    fn sample(&self, t: f64) -> WorkspaceSample;
}

/// Quintic rest-to-rest time scaling on `τ ∈ [0, 1]`: `(s, ds/dτ, d²s/dτ²)`.
#[inline]
pub fn quintic(tau: f64) -> (f64, f64, f64) {
    let t = tau.clamp(0.0, 1.0);
    let t2 = t * t;
    let t3 = t2 * t;
    (
        t3 * (10.0 - 15.0 * t + 6.0 * t2),
        30.0 * t2 * (1.0 - 2.0 * t + t2),
        60.0 * t * (1.0 - 3.0 * t + 2.0 * t2),
    )
}

fn check_vec(what: &'static str, v: &Vector3<f64>) -> Result<()> {
    crate::error::check_finite(what, v.as_slice())
}

fn check_duration(what: &'static str, d: f64) -> Result<()> {
    if !(d.is_finite() && d > 0.0) {
        return Err(Error::OutOfRange {
            what,
            value: d,
            expected: "a finite duration > 0 s",
        });
    }
    Ok(())
}

/// Straight segments through waypoints, each rest-to-rest, repeated `laps` times.
#[derive(Clone, Debug, PartialEq)]
pub struct Polyline {
    points: heapless::Vec<Vector3<f64>, MAX_WAYPOINTS>,
    /// Start time of segment k within one lap \[s\].
    starts: heapless::Vec<f64, MAX_WAYPOINTS>,
    lap: f64,
    laps: u32,
}

impl Polyline {
    /// Through `points` (≥ 2), segment k taking `durations[k]` seconds.
    pub fn new(points: &[Vector3<f64>], durations: &[f64], laps: u32) -> Result<Self> {
        if points.len() < 2 || points.len() > MAX_WAYPOINTS {
            return Err(Error::OutOfRange {
                what: "number of waypoints",
                value: points.len() as f64,
                expected: "2 to 256",
            });
        }
        if durations.len() != points.len() - 1 {
            return Err(Error::DimensionMismatch {
                what: "segment durations",
                expected: points.len() - 1,
                got: durations.len(),
            });
        }
        if laps == 0 {
            return Err(Error::OutOfRange {
                what: "laps",
                value: 0.0,
                expected: ">= 1",
            });
        }
        let (first, last) = (points[0], points[points.len() - 1]);
        if laps > 1 && (first - last).norm() > 1e-12 {
            // Repeating an open path would jump back to its start.
            return Err(Error::OutOfRange {
                what: "laps",
                value: laps as f64,
                expected:
                    "1 for an open path: laps repeat only closed paths (last waypoint = first)",
            });
        }
        let mut pts = heapless::Vec::new();
        let mut starts = heapless::Vec::new();
        let mut t = 0.0;
        for (k, p) in points.iter().enumerate() {
            check_vec("waypoint", p)?;
            let _ = pts.push(*p);
            if k < durations.len() {
                check_duration("segment duration", durations[k])?;
                let _ = starts.push(t);
                t += durations[k];
            }
        }
        Ok(Self {
            points: pts,
            starts,
            lap: t,
            laps,
        })
    }

    /// A closed rectangle from `start` along edge `e1`, then `e2` (both \[m\]),
    /// back along −e1 and −e2: each edge rest-to-rest, `edge_time` = (t1, t2) \[s\].
    pub fn rectangle(
        start: Vector3<f64>,
        e1: Vector3<f64>,
        e2: Vector3<f64>,
        edge_time: (f64, f64),
        laps: u32,
    ) -> Result<Self> {
        for (what, e) in [("rectangle edge 1", &e1), ("rectangle edge 2", &e2)] {
            check_vec(what, e)?;
            if e.norm() <= 0.0 {
                return Err(Error::OutOfRange {
                    what,
                    value: 0.0,
                    expected: "a non-zero edge",
                });
            }
        }
        let p = [start, start + e1, start + e1 + e2, start + e2, start];
        Self::new(
            &p,
            &[edge_time.0, edge_time.1, edge_time.0, edge_time.1],
            laps,
        )
    }

    /// A line from `a` to `b` and back (one lap = there and back).
    pub fn line(a: Vector3<f64>, b: Vector3<f64>, duration: f64, laps: u32) -> Result<Self> {
        Self::new(&[a, b, a], &[duration, duration], laps)
    }

    /// The waypoints of one lap.
    pub fn points(&self) -> &[Vector3<f64>] {
        &self.points
    }

    /// Laps the path runs.
    pub fn laps(&self) -> u32 {
        self.laps
    }

    /// Duration of one lap \[s\].
    pub fn lap_time(&self) -> f64 {
        self.lap
    }

    /// Whether the path ends where it starts (so laps can repeat it).
    pub fn is_closed(&self) -> bool {
        (self.points[0] - self.points[self.points.len() - 1]).norm() <= 1e-12
    }

    /// The same path run `laps` times (≥ 1; more than 1 only if closed).
    pub fn with_laps(&self, laps: u32) -> Result<Self> {
        let mut durations: heapless::Vec<f64, MAX_WAYPOINTS> = heapless::Vec::new();
        let n = self.starts.len();
        for k in 0..n {
            let end = if k + 1 < n {
                self.starts[k + 1]
            } else {
                self.lap
            };
            let _ = durations.push(end - self.starts[k]);
        }
        Self::new(&self.points, &durations, laps)
    }
}

impl Trajectory for Polyline {
    fn duration(&self) -> f64 {
        self.lap * self.laps as f64
    }

    fn sample(&self, t: f64) -> WorkspaceSample {
        let total = self.duration();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, total) };
        let n = self.starts.len();
        let last = || WorkspaceSample {
            x: self.points[n],
            ..Default::default()
        };
        if t >= total {
            return last();
        }
        let tl = t - libm::floor(t / self.lap) * self.lap;
        let k = self
            .starts
            .iter()
            .rposition(|&s| s <= tl)
            .unwrap_or_default();
        let t0 = self.starts[k];
        let dur = if k + 1 < n {
            self.starts[k + 1] - t0
        } else {
            self.lap - t0
        };
        let (s, ds, dds) = quintic((tl - t0) / dur);
        let d = self.points[k + 1] - self.points[k];
        WorkspaceSample {
            x: self.points[k] + d * s,
            xd: d * (ds / dur),
            xdd: d * (dds / (dur * dur)),
        }
    }
}

/// A circle in the plane spanned by unit vectors `u`, `v` about `center`,
/// starting at `center + radius·u`; each lap is rest-to-rest.
#[derive(Clone, Debug, PartialEq)]
pub struct Circle {
    center: Vector3<f64>,
    u: Vector3<f64>,
    v: Vector3<f64>,
    radius: f64,
    period: f64,
    laps: u32,
}

impl Circle {
    /// A circle starting at `start`, with centre `start − radius·u`; `normal` fixes
    /// the plane (`v = normal × u`).
    pub fn new(
        start: Vector3<f64>,
        u: Vector3<f64>,
        normal: Vector3<f64>,
        radius: f64,
        period: f64,
        laps: u32,
    ) -> Result<Self> {
        check_vec("circle start", &start)?;
        check_vec("circle axis", &u)?;
        check_vec("circle normal", &normal)?;
        check_duration("circle period", period)?;
        if !(radius.is_finite() && radius > 0.0) {
            return Err(Error::OutOfRange {
                what: "circle radius",
                value: radius,
                expected: "> 0 m",
            });
        }
        if laps == 0 {
            return Err(Error::OutOfRange {
                what: "laps",
                value: 0.0,
                expected: ">= 1",
            });
        }
        let u = u.try_normalize(1e-12).ok_or(Error::OutOfRange {
            what: "circle axis",
            value: 0.0,
            expected: "non-zero",
        })?;
        let v = normal
            .cross(&u)
            .try_normalize(1e-12)
            .ok_or(Error::OutOfRange {
                what: "circle normal",
                value: 0.0,
                expected: "non-zero and not parallel to the axis",
            })?;
        Ok(Self {
            center: start - u * radius,
            u,
            v,
            radius,
            period,
            laps,
        })
    }
}

impl Trajectory for Circle {
    fn duration(&self) -> f64 {
        self.period * self.laps as f64
    }

    fn sample(&self, t: f64) -> WorkspaceSample {
        let total = self.duration();
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, total) };
        let tl = if t >= total {
            self.period
        } else {
            t - libm::floor(t / self.period) * self.period
        };
        let (s, ds, dds) = quintic(tl / self.period);
        let tau = core::f64::consts::TAU;
        let th = tau * s;
        let thd = tau * ds / self.period;
        let thdd = tau * dds / (self.period * self.period);
        let (sn, cs) = libm::sincos(th);
        let r = self.radius;
        let radial = self.u * cs + self.v * sn;
        let tangent = -self.u * sn + self.v * cs;
        WorkspaceSample {
            x: self.center + radial * r,
            xd: tangent * (r * thd),
            xdd: tangent * (r * thdd) - radial * (r * thd * thd),
        }
    }
}

/// Any of the built-in trajectories (static dispatch for the control loop).
// No allocator in the core: the waypoints live inline, so the variants differ in size.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum WorkspaceTrajectory {
    /// Waypoints, rectangle or line.
    Polyline(Polyline),
    /// Circle.
    Circle(Circle),
}

impl Trajectory for WorkspaceTrajectory {
    fn duration(&self) -> f64 {
        match self {
            Self::Polyline(p) => p.duration(),
            Self::Circle(c) => c.duration(),
        }
    }
    fn sample(&self, t: f64) -> WorkspaceSample {
        match self {
            Self::Polyline(p) => p.sample(t),
            Self::Circle(c) => c.sample(t),
        }
    }
}

/// Why a waypoint CSV was refused; lines are counted from 1.
#[cfg(feature = "std")]
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum CsvError {
    /// A row without exactly the four columns `t,x,y,z`.
    #[error("line {line}: expected 4 columns t,x,y,z, found {found}")]
    Columns {
        /// The line.
        line: usize,
        /// Columns found.
        found: usize,
    },
    /// A field that is not a number (after the first data row).
    #[error("line {line}: `{field}` is not a number in `{row}`")]
    NotANumber {
        /// The line.
        line: usize,
        /// The field.
        field: std::string::String,
        /// The whole row.
        row: std::string::String,
    },
    /// NaN or an infinity.
    #[error("line {line}: value {value} is not finite")]
    NonFinite {
        /// The line.
        line: usize,
        /// The value.
        value: f64,
    },
    /// Arrival times must increase.
    #[error("line {line}: time {time} s is not after the previous {previous} s")]
    TimeNotIncreasing {
        /// The line.
        line: usize,
        /// Its time \[s\].
        time: f64,
        /// The previous row's time \[s\].
        previous: f64,
    },
    /// Fewer than two waypoints.
    #[error("need at least 2 waypoints, found {found}")]
    TooFew {
        /// Waypoints found.
        found: usize,
    },
    /// The waypoints do not make a path (too many, bad durations).
    #[error("{0}")]
    Path(Error),
}

/// Parse waypoints from CSV text: rows `t,x,y,z` (arrival time \[s\], position
/// \[m\]); `#` comments and a header row are allowed; times strictly increasing,
/// the first row is the start (its time is the start time).
#[cfg(feature = "std")]
pub fn polyline_from_csv(text: &str, laps: u32) -> core::result::Result<Polyline, CsvError> {
    use std::vec::Vec;
    let mut pts = Vec::new();
    let mut times: Vec<f64> = Vec::new();
    for (ln, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let cols: Vec<&str> = line.split(',').map(|c| c.trim()).collect();
        if cols.len() != 4 {
            return Err(CsvError::Columns {
                line: ln + 1,
                found: cols.len(),
            });
        }
        let mut nums = [0.0; 4];
        let mut bad = None;
        for (n, c) in nums.iter_mut().zip(&cols) {
            match c.parse::<f64>() {
                Ok(v) => *n = v,
                Err(_) => {
                    bad = Some(*c);
                    break;
                }
            }
        }
        match bad {
            Some(_) if pts.is_empty() && times.is_empty() => continue, // header
            Some(field) => {
                return Err(CsvError::NotANumber {
                    line: ln + 1,
                    field: field.into(),
                    row: line.into(),
                })
            }
            None => {}
        }
        if let Some(value) = nums.iter().copied().find(|x| !x.is_finite()) {
            return Err(CsvError::NonFinite {
                line: ln + 1,
                value,
            });
        }
        if let Some(&previous) = times.last() {
            if nums[0] <= previous {
                return Err(CsvError::TimeNotIncreasing {
                    line: ln + 1,
                    time: nums[0],
                    previous,
                });
            }
        }
        times.push(nums[0]);
        pts.push(Vector3::new(nums[1], nums[2], nums[3]));
    }
    if pts.len() < 2 {
        return Err(CsvError::TooFew { found: pts.len() });
    }
    let durations: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    Polyline::new(&pts, &durations, laps).map_err(CsvError::Path)
}

#[cfg(all(test, feature = "std"))]
mod csv_tests {
    use super::*;

    #[test]
    fn csv_errors_carry_the_line_and_value() {
        let e = polyline_from_csv("t,x,y,z\n0,0,0,0\n1,0,0\n", 1).unwrap_err();
        assert_eq!(e, CsvError::Columns { line: 3, found: 3 });
        let e = polyline_from_csv("0,0,0,0\n1,a,0,0\n", 1).unwrap_err();
        assert!(matches!(e, CsvError::NotANumber { line: 2, ref field, .. } if field == "a"));
        let e = polyline_from_csv("0,0,0,0\n1,inf,0,0\n", 1).unwrap_err();
        assert!(matches!(e, CsvError::NonFinite { line: 2, .. }));
        let e = polyline_from_csv("1,0,0,0\n# c\n1,1,0,0\n", 1).unwrap_err();
        assert_eq!(
            e,
            CsvError::TimeNotIncreasing {
                line: 3,
                time: 1.0,
                previous: 1.0
            }
        );
        assert_eq!(
            polyline_from_csv("t,x,y,z\n0,0,0,0\n", 1).unwrap_err(),
            CsvError::TooFew { found: 1 }
        );
        // Two rows 2 s apart: one segment, 0.1 m along x.
        let p = polyline_from_csv("0,0,0,0\n2,0.1,0,0\n", 1).unwrap();
        assert_eq!(p.lap_time(), 2.0);
        assert_eq!(p.points()[1], Vector3::new(0.1, 0.0, 0.0));
    }
}
