//! Figures in the spirit of the paper's Figs. 5–7 (joint tracking, joint
//! errors, workspace tracking), a controller comparison and the sweep, each as
//! PNG and SVG. Text uses the embedded DejaVu Sans (no system font library).

use crate::error::{AppError, AppResult};
use crate::experiment::RunResult;
use crate::png::PngBackend;
use crate::report::num;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle, RGBColor};
use std::path::{Path, PathBuf};
use std::sync::Once;

/// DejaVu Sans, from Debian's fonts-dejavu-core (licence: `assets/LICENSE-DejaVu.txt`).
static FONT: &[u8] = include_bytes!("assets/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

fn init_font() -> AppResult<()> {
    static ONCE: Once = Once::new();
    let mut ok = true;
    ONCE.call_once(|| ok = register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok {
        Ok(())
    } else {
        Err(AppError::runtime("embedded plot font is invalid"))
    }
}

const DESIRED: RGBColor = RGBColor(30, 90, 200);
const MEASURED: RGBColor = RGBColor(215, 40, 40);
const ERROR: RGBColor = RGBColor(160, 30, 120);
const GRID: RGBColor = RGBColor(225, 225, 225);

/// The colour of a controller in comparison plots.
fn controller_color(name: &str, k: usize) -> RGBColor {
    match name {
        "hierarchical" => RGBColor(215, 40, 40),
        "hierarchical_robust" => RGBColor(230, 140, 20),
        "pd_gravity" => RGBColor(30, 90, 200),
        "computed_torque" => RGBColor(30, 150, 60),
        "slotine_li" => RGBColor(130, 60, 180),
        _ => {
            let c = Palette99::pick(k).to_rgba();
            RGBColor(c.0, c.1, c.2)
        }
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

/// A figure that can be drawn on any plotters backend.
trait Figure {
    /// Pixel size.
    fn size(&self) -> (u32, u32);
    /// Draw on `root` (already white).
    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB>;
}

/// Render `fig` as `dir/stem.png` and `dir/stem.svg`.
fn save(fig: &impl Figure, dir: &Path, stem: &str) -> AppResult<Vec<PathBuf>> {
    init_font()?;
    let png = dir.join(format!("{stem}.png"));
    let svg = dir.join(format!("{stem}.svg"));
    let fail = |p: &Path, e: String| AppError::runtime(format!("plot `{}`: {e}", p.display()));
    {
        let backend = PngBackend::new(&png, fig.size(), FONT)
            .ok_or_else(|| AppError::runtime("embedded plot font is invalid"))?;
        let root = backend.into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&png, e.to_string()))?;
        fig.draw(&root).map_err(|e| fail(&png, e.to_string()))?;
        root.present().map_err(|e| fail(&png, e.to_string()))?;
    }
    {
        let root = SVGBackend::new(&svg, fig.size()).into_drawing_area();
        root.fill(&WHITE).map_err(|e| fail(&svg, e.to_string()))?;
        fig.draw(&root).map_err(|e| fail(&svg, e.to_string()))?;
        root.present().map_err(|e| fail(&svg, e.to_string()))?;
    }
    Ok(vec![png, svg])
}

fn font(size: u32) -> TextStyle<'static> {
    TextStyle::from((FAMILY, size).into_font())
}

/// Axis range with a margin; never empty.
fn range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 1e-12 * (lo.abs() + hi.abs()) && span > 0.0 {
        0.06 * span
    } else {
        (0.01 * hi.abs()).max(1e-9)
    };
    (lo - pad, hi + pad)
}

/// Like [`range`], with a quarter of the span added on top for the legend.
fn range_legend(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = range(vals);
    (lo, hi + 0.3 * (hi - lo))
}

/// Tick labels with as many decimals as the span needs.
fn tick_fmt(lo: f64, hi: f64) -> impl Fn(&f64) -> String {
    let span = (hi - lo).abs().max(1e-300);
    let dec = (1 - span.log10().floor() as i32).clamp(0, 8) as usize;
    move |v: &f64| {
        let s = format!("{v:.dec$}");
        if s.starts_with('-') && s[1..].chars().all(|c| c == '0' || c == '.') {
            s[1..].to_string()
        } else {
            s
        }
    }
}

/// Indices of at most `max` samples, evenly strided, last included.
fn stride(n: usize, max: usize) -> Vec<usize> {
    if n <= max {
        return (0..n).collect();
    }
    let step = n.div_ceil(max);
    let mut v: Vec<usize> = (0..n).step_by(step).collect();
    if v.last() != Some(&(n - 1)) {
        v.push(n - 1);
    }
    v
}

/// Min/max decimation: for each of `buckets` chunks, its smallest and largest
/// sample in time order, so peaks and chattering survive.
fn minmax(t: &[f64], y: impl Fn(usize) -> f64, buckets: usize) -> Vec<(f64, f64)> {
    let n = t.len();
    if n <= 2 * buckets {
        return (0..n).map(|k| (t[k], y(k))).collect();
    }
    let size = n.div_ceil(buckets);
    let mut out = Vec::with_capacity(2 * buckets + 2);
    let mut start = 0;
    while start < n {
        let end = (start + size).min(n);
        let (mut kmin, mut kmax) = (start, start);
        for k in start..end {
            if y(k) < y(kmin) {
                kmin = k;
            }
            if y(k) > y(kmax) {
                kmax = k;
            }
        }
        let (a, b) = if kmin <= kmax {
            (kmin, kmax)
        } else {
            (kmax, kmin)
        };
        out.push((t[a], y(a)));
        if b != a {
            out.push((t[b], y(b)));
        }
        start = end;
    }
    out
}

/// A thousand times finer unit when every value is below 0.1 of `unit`.
fn fine_unit(max_abs: f64, unit: &'static str) -> (f64, &'static str) {
    if max_abs >= 0.1 {
        return (1.0, unit);
    }
    match unit {
        "mm" => (1e3, "µm"),
        "mrad" => (1e3, "µrad"),
        _ => (1.0, unit),
    }
}

fn grid_shape(n: usize) -> (usize, usize) {
    let cols = if n <= 3 { 1 } else { 2 };
    (n.div_ceil(cols), cols)
}

fn joint_kind(r: &RunResult, i: usize) -> &'static str {
    if r.joints[i].prismatic {
        "prismatic"
    } else {
        "revolute"
    }
}

/// Position of joint i in plot units (mm for prismatic, rad for revolute).
fn pos_scale(r: &RunResult, i: usize) -> (f64, &'static str) {
    if r.joints[i].prismatic {
        (1e3, "mm")
    } else {
        (1.0, "rad")
    }
}

fn draw_info<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    lines: &[String],
) -> DrawResult<DB> {
    let style = font(17);
    for (k, l) in lines.iter().enumerate() {
        area.draw(&Text::new(
            l.clone(),
            (40, 50 + 30 * k as i32),
            style.clone(),
        ))?;
    }
    Ok(())
}

fn info_lines(r: &RunResult, context: &str) -> Vec<String> {
    let m = &r.metrics;
    let mut v = vec![
        format!("controller: {}", r.controller),
        context.to_string(),
        format!(
            "workspace error: RMS {} mm, max {} mm",
            num(m.ws_rms * 1e3, 3),
            num(m.ws_max * 1e3, 3)
        ),
    ];
    for (i, j) in r.joints.iter().enumerate() {
        let (u, s) = j.err_unit();
        v.push(format!(
            "q{}: RMS error {} {u}, max {} {u}",
            i + 1,
            num(m.joint_rms[i] * s, 3),
            num(m.joint_max[i] * s, 3)
        ));
    }
    v
}

/// The legend box every figure uses, at `pos`, in a `size`-point font.
fn draw_legend<'a, DB: DrawingBackend + 'a, CT: CoordTranslate>(
    chart: &mut ChartContext<'a, DB, CT>,
    pos: SeriesLabelPosition,
    size: u32,
) -> DrawResult<DB> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .label_font(font(size))
        .draw()?;
    Ok(())
}

/// Paper Fig. 5: q and q_d per joint.
struct JointTracking<'a> {
    r: &'a RunResult,
    context: &'a str,
}

impl Figure for JointTracking<'_> {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = grid_shape(self.r.dof());
        (if cols == 1 { 1100 } else { 1500 }, 80 + 300 * rows as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let r = self.r;
        let n = r.dof();
        let root = root.titled(
            &format!(
                "Joint space tracking, desired vs measured — {} (cf. paper Fig. 5)",
                r.controller
            ),
            font(26),
        )?;
        let (rows, cols) = grid_shape(n);
        let cells = root.split_evenly((rows, cols));
        let idx = stride(r.len(), 1500);
        let t1 = r.t.last().copied().unwrap_or(1.0);
        for (i, cell) in cells.iter().enumerate().take(n) {
            let (s, unit) = pos_scale(r, i);
            let qd = |k: usize| r.q_d[k * n + i] * s;
            let q = |k: usize| r.q[k * n + i] * s;
            let (lo, hi) = range_legend(idx.iter().flat_map(|&k| [qd(k), q(k)]));
            let mut chart = ChartBuilder::on(cell)
                .caption(format!("joint {} ({})", i + 1, joint_kind(r, i)), font(20))
                .margin(12)
                .margin_right(28)
                .x_label_area_size(50)
                .y_label_area_size(78)
                .build_cartesian_2d(0.0..t1, lo..hi)?;
            let yf = tick_fmt(lo, hi);
            chart
                .configure_mesh()
                .light_line_style(GRID)
                .max_light_lines(2)
                .x_desc("t [s]")
                .y_desc(format!("q{} [{unit}]", i + 1))
                .label_style(font(15))
                .axis_desc_style(font(16))
                .y_label_formatter(&yf)
                .draw()?;
            chart
                .draw_series(LineSeries::new(
                    idx.iter().map(|&k| (r.t[k], qd(k))),
                    DESIRED.stroke_width(4),
                ))?
                .label("desired")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], DESIRED.stroke_width(4))
                });
            chart
                .draw_series(LineSeries::new(
                    idx.iter().map(|&k| (r.t[k], q(k))),
                    MEASURED.stroke_width(2),
                ))?
                .label("measured")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], MEASURED.stroke_width(2))
                });
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
        }
        if rows * cols > n {
            draw_info(&cells[n], &info_lines(r, self.context))?;
        }
        Ok(())
    }
}

/// Paper Fig. 6: q_d − q per joint.
struct JointErrors<'a> {
    r: &'a RunResult,
    context: &'a str,
}

impl Figure for JointErrors<'_> {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = grid_shape(self.r.dof());
        (if cols == 1 { 1100 } else { 1500 }, 80 + 300 * rows as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let r = self.r;
        let n = r.dof();
        let root = root.titled(
            &format!(
                "Joint tracking errors q_d − q — {} (cf. paper Fig. 6)",
                r.controller
            ),
            font(26),
        )?;
        let (rows, cols) = grid_shape(n);
        let cells = root.split_evenly((rows, cols));
        let t1 = r.t.last().copied().unwrap_or(1.0);
        for (i, cell) in cells.iter().enumerate().take(n) {
            let (unit, s0) = r.joints[i].err_unit();
            let (f, unit) = fine_unit(r.metrics.joint_max[i] * s0, unit);
            let s = s0 * f;
            let e = |k: usize| (r.q_d[k * n + i] - r.q[k * n + i]) * s;
            let pts = minmax(&r.t, e, 800);
            let (lo, hi) = range_legend(pts.iter().map(|p| p.1).chain([0.0]));
            let mut chart = ChartBuilder::on(cell)
                .caption(
                    format!(
                        "joint {} — RMS {:.4} {unit}, max {:.4} {unit}",
                        i + 1,
                        r.metrics.joint_rms[i] * s,
                        r.metrics.joint_max[i] * s
                    ),
                    font(20),
                )
                .margin(12)
                .margin_right(28)
                .x_label_area_size(50)
                .y_label_area_size(78)
                .build_cartesian_2d(0.0..t1, lo..hi)?;
            let yf = tick_fmt(lo, hi);
            chart
                .configure_mesh()
                .light_line_style(GRID)
                .max_light_lines(2)
                .x_desc("t [s]")
                .y_desc(format!("e{} [{unit}]", i + 1))
                .label_style(font(15))
                .axis_desc_style(font(16))
                .y_label_formatter(&yf)
                .draw()?;
            chart.draw_series(LineSeries::new([(0.0, 0.0), (t1, 0.0)], BLACK.mix(0.5)))?;
            chart
                .draw_series(LineSeries::new(pts, ERROR.stroke_width(1)))?
                .label("error q_d − q")
                .legend(|(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], ERROR.stroke_width(2))
                });
            draw_legend(&mut chart, SeriesLabelPosition::UpperRight, 15)?;
        }
        if rows * cols > n {
            draw_info(&cells[n], &info_lines(r, self.context))?;
        }
        Ok(())
    }
}

/// Paper Fig. 7: the tool path in 3-D and per axis, and |x − x_d|.
struct Workspace<'a> {
    r: &'a RunResult,
}

impl<'a> Figure for Workspace<'a> {
    fn size(&self) -> (u32, u32) {
        (1700, 1000)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let r: &'a RunResult = self.r;
        let root = root.titled(
            &format!(
                "Workspace tracking of the tool point — {} (cf. paper Fig. 7)",
                r.controller
            ),
            font(26),
        )?;
        let (left, right) = root.split_horizontally(820);
        let idx = stride(r.len(), 1500);
        let mm = |p: &[f64; 3], a: usize| p[a] * 1e3;

        // 3-D path, equal scale on every axis; plotters' vertical axis is its
        // second one, so the robot's z goes there.
        let mut half = 1e-3f64;
        let mut mid = [0.0; 3];
        for (a, m) in mid.iter_mut().enumerate() {
            let (lo, hi) = range(idx.iter().flat_map(|&k| [mm(&r.x[k], a), mm(&r.x_d[k], a)]));
            *m = 0.5 * (lo + hi);
            half = half.max(0.5 * (hi - lo));
        }
        let rng = |a: usize| (mid[a] - half)..(mid[a] + half);
        let mut chart = ChartBuilder::on(&left)
            .caption("3-D path [mm] (base frame; z up)", font(20))
            .margin(20)
            .build_cartesian_3d(rng(0), rng(2), rng(1))?;
        chart.with_projection(|mut p| {
            p.yaw = 0.75;
            p.pitch = 0.45;
            p.scale = 0.8;
            p.into_matrix()
        });
        chart
            .configure_axes()
            .light_grid_style(GRID)
            .max_light_lines(4)
            .label_style(font(14))
            .draw()?;
        // Drawn in pieces: plotters fills a wide polyline as one polygon, and
        // the second lap over the first would cancel it out (hollow line).
        let idx_ref = &idx;
        let path3 = |pts: &'a [[f64; 3]], style: ShapeStyle| {
            idx_ref.chunks(100).map(move |ch| {
                let mut v: Vec<(f64, f64, f64)> = ch
                    .iter()
                    .map(|&k| (mm(&pts[k], 0), mm(&pts[k], 2), mm(&pts[k], 1)))
                    .collect();
                let after = idx_ref.partition_point(|&k| k <= ch[ch.len() - 1]);
                if let Some(&next) = idx_ref.get(after) {
                    v.push((mm(&pts[next], 0), mm(&pts[next], 2), mm(&pts[next], 1)));
                }
                PathElement::new(v, style)
            })
        };
        chart
            .draw_series(path3(&r.x_d, DESIRED.stroke_width(2)))?
            .label("desired")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], DESIRED.stroke_width(2)));
        chart
            .draw_series(path3(&r.x, MEASURED.stroke_width(1)))?
            .label("measured")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], MEASURED.stroke_width(1)));
        let (lo0, hi0, lo1, hi1, lo2, hi2) = (
            rng(0).start,
            rng(0).end,
            rng(1).start,
            rng(1).end,
            rng(2).start,
            rng(2).end,
        );
        let axis_font = font(18);
        chart.draw_series([
            Text::new(
                "x [mm]",
                (0.5 * (lo0 + hi0), lo2, hi1 + 0.25 * half),
                axis_font.clone(),
            ),
            Text::new(
                "y [mm]",
                (hi0 + 0.25 * half, lo2, 0.5 * (lo1 + hi1)),
                axis_font.clone(),
            ),
            Text::new("z [mm]", (lo0, hi2 + 0.12 * half, hi1), axis_font.clone()),
        ])?;
        draw_legend(&mut chart, SeriesLabelPosition::UpperLeft, 15)?;

        // Per axis, then the error norm.
        let rows = right.split_evenly((4, 1));
        let t1 = r.t.last().copied().unwrap_or(1.0);
        for (a, name) in ["x", "y", "z"].iter().enumerate() {
            let (lo, hi) =
                range_legend(idx.iter().flat_map(|&k| [mm(&r.x[k], a), mm(&r.x_d[k], a)]));
            let mut c = ChartBuilder::on(&rows[a])
                .margin(8)
                .margin_right(28)
                .x_label_area_size(50)
                .y_label_area_size(78)
                .build_cartesian_2d(0.0..t1, lo..hi)?;
            let yf = tick_fmt(lo, hi);
            c.configure_mesh()
                .light_line_style(GRID)
                .max_light_lines(2)
                .x_desc("t [s]")
                .y_desc(format!("{name} [mm]"))
                .label_style(font(14))
                .axis_desc_style(font(16))
                .y_label_formatter(&yf)
                .draw()?;
            c.draw_series(LineSeries::new(
                idx.iter().map(|&k| (r.t[k], mm(&r.x_d[k], a))),
                DESIRED.stroke_width(4),
            ))?
            .label(format!("{name} desired"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], DESIRED.stroke_width(4)));
            c.draw_series(LineSeries::new(
                idx.iter().map(|&k| (r.t[k], mm(&r.x[k], a))),
                MEASURED.stroke_width(2),
            ))?
            .label(format!("{name} measured"))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], MEASURED.stroke_width(2)));
            draw_legend(&mut c, SeriesLabelPosition::UpperRight, 14)?;
        }
        let (f, eu) = fine_unit(r.metrics.ws_max * 1e3, "mm");
        let err = |k: usize| {
            let (p, d) = (&r.x[k], &r.x_d[k]);
            1e3 * f * ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2)).sqrt()
        };
        let pts = minmax(&r.t, err, 600);
        let (_, hi) = range_legend(pts.iter().map(|p| p.1).chain([0.0]));
        let mut c = ChartBuilder::on(&rows[3])
            .margin(8)
            .margin_right(28)
            .x_label_area_size(50)
            .y_label_area_size(78)
            .build_cartesian_2d(0.0..t1, 0.0..hi)?;
        let yf = tick_fmt(0.0, hi);
        c.configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("t [s]")
            .y_desc(format!("|x − x_d| [{eu}]"))
            .label_style(font(14))
            .axis_desc_style(font(16))
            .y_label_formatter(&yf)
            .draw()?;
        c.draw_series(LineSeries::new(pts, ERROR.stroke_width(1)))?
            .label(format!(
                "error: RMS {:.4} {eu}, max {:.4} {eu}",
                r.metrics.ws_rms * 1e3 * f,
                r.metrics.ws_max * 1e3 * f
            ))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], ERROR.stroke_width(2)));
        draw_legend(&mut c, SeriesLabelPosition::UpperRight, 14)?;
        Ok(())
    }
}

/// |x − x_d| of every controller on a log scale.
struct Comparison<'a> {
    results: &'a [RunResult],
    context: &'a str,
}

impl Figure for Comparison<'_> {
    fn size(&self) -> (u32, u32) {
        (1400, 700)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let root = root.titled(
            &format!("Workspace error of every controller — {}", self.context),
            font(24),
        )?;
        let series: Vec<(&RunResult, Vec<(f64, f64)>)> = self
            .results
            .iter()
            .map(|r| {
                let err = |k: usize| {
                    let (p, d) = (&r.x[k], &r.x_d[k]);
                    1e3 * ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2))
                        .sqrt()
                };
                (r, minmax(&r.t, err, 700))
            })
            .collect();
        let hi = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold(1e-6f64, f64::max)
            * 2.0;
        let floor = (hi * 1e-5).max(1e-7);
        let lo = 10f64.powf(
            series
                .iter()
                .flat_map(|s| s.1.iter().map(|p| p.1))
                .filter(|v| *v > 0.0)
                .fold(hi, f64::min)
                .max(floor)
                .log10()
                .floor(),
        );
        let t1 = self
            .results
            .iter()
            .filter_map(|r| r.t.last().copied())
            .fold(1e-3, f64::max);
        let mut chart = ChartBuilder::on(&root)
            .margin(16)
            .x_label_area_size(46)
            .y_label_area_size(90)
            .build_cartesian_2d(0.0..t1, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("t [s]")
            .y_desc("|x − x_d| [mm] (log scale)")
            .label_style(font(15))
            .axis_desc_style(font(17))
            .y_label_formatter(&|v: &f64| format!("{v:.0e}"))
            .draw()?;
        for (k, (r, pts)) in series.into_iter().enumerate() {
            let c = controller_color(r.controller, k);
            chart
                .draw_series(LineSeries::new(
                    pts.into_iter().map(|(t, v)| (t, v.max(lo))),
                    c.stroke_width(2),
                ))?
                .label(format!(
                    "{} (RMS {:.4} mm)",
                    r.controller,
                    r.metrics.ws_rms * 1e3
                ))
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(3))
                });
        }
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 16)?;
        Ok(())
    }
}

/// One line of the sweep plot: a controller's workspace RMS [m] per mismatch [%].
pub struct SweepSeries {
    /// Controller name.
    pub controller: &'static str,
    /// (mismatch [%], workspace RMS [m]) for the runs that finished.
    pub points: Vec<(f64, f64)>,
}

struct Sweep<'a> {
    series: &'a [SweepSeries],
    context: &'a str,
}

impl Figure for Sweep<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 750)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let root = root.titled(
            &format!("Workspace RMS error vs model mismatch — {}", self.context),
            font(24),
        )?;
        let all = || self.series.iter().flat_map(|s| s.points.iter());
        let (m0, m1) = range(all().map(|p| p.0));
        let vals = || all().map(|p| p.1 * 1e3).filter(|v| *v > 0.0);
        let hi = vals().fold(1e-6f64, f64::max) * 2.0;
        let lo = vals().fold(hi, f64::min) * 0.5;
        let mut chart = ChartBuilder::on(&root)
            .margin(16)
            .x_label_area_size(46)
            .y_label_area_size(90)
            .build_cartesian_2d(m0..m1, (lo..hi).log_scale())?;
        chart
            .configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("plant mass and inertia mismatch [%]")
            .y_desc("workspace RMS error [mm] (log scale)")
            .label_style(font(15))
            .axis_desc_style(font(17))
            .y_label_formatter(&|v: &f64| format!("{v:.0e}"))
            .draw()?;
        // Earlier series wider, so lines that coincide stay visible.
        let n = self.series.len();
        for (k, s) in self.series.iter().enumerate() {
            let c = controller_color(s.controller, k);
            let w = 2 * (n - k) as u32;
            let pts: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1 * 1e3)).collect();
            chart
                .draw_series(LineSeries::new(pts.clone(), c.stroke_width(w)))?
                .label(s.controller)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(w))
                });
            chart.draw_series(pts.into_iter().map(|p| Circle::new(p, 2 + w, c.filled())))?;
        }
        draw_legend(&mut chart, SeriesLabelPosition::LowerRight, 16)?;
        Ok(())
    }
}

/// The stems of the three per-run figures (Figs. 5, 6, 7).
fn run_stems(controller: &str) -> [String; 3] {
    ["joints", "joint_errors", "workspace"].map(|f| format!("{controller}_{f}"))
}

/// `stem.png` and `stem.svg`.
fn both(stem: &str) -> [String; 2] {
    [format!("{stem}.png"), format!("{stem}.svg")]
}

const COMPARISON: &str = "comparison";
const SWEEP: &str = "sweep";

/// Every file name [`plot_run`] may write for `controller`.
pub fn run_file_names(controller: &str) -> Vec<String> {
    run_stems(controller).iter().flat_map(|s| both(s)).collect()
}

/// The file names [`plot_comparison`] may write.
pub fn comparison_file_names() -> Vec<String> {
    both(COMPARISON).to_vec()
}

/// The file names [`plot_sweep`] may write.
pub fn sweep_file_names() -> Vec<String> {
    both(SWEEP).to_vec()
}

/// The three per-run figures (Figs. 5, 6, 7): `<controller>_joints`,
/// `<controller>_joint_errors`, `<controller>_workspace`, PNG and SVG.
pub fn plot_run(r: &RunResult, dir: &Path, context: &str) -> AppResult<Vec<PathBuf>> {
    if r.len() < 2 {
        return Ok(Vec::new());
    }
    let [joints, errors, workspace] = run_stems(r.controller);
    let mut files = save(&JointTracking { r, context }, dir, &joints)?;
    files.extend(save(&JointErrors { r, context }, dir, &errors)?);
    files.extend(save(&Workspace { r }, dir, &workspace)?);
    Ok(files)
}

/// `comparison.png/svg`: every controller's workspace error.
pub fn plot_comparison(
    results: &[RunResult],
    dir: &Path,
    context: &str,
) -> AppResult<Vec<PathBuf>> {
    if results.iter().all(|r| r.len() < 2) {
        return Ok(Vec::new());
    }
    save(&Comparison { results, context }, dir, COMPARISON)
}

/// `sweep.png/svg`: workspace RMS against mismatch.
pub fn plot_sweep(series: &[SweepSeries], dir: &Path, context: &str) -> AppResult<Vec<PathBuf>> {
    if series.iter().all(|s| s.points.is_empty()) {
        return Ok(Vec::new());
    }
    save(&Sweep { series, context }, dir, SWEEP)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decimation_keeps_extremes_and_ends() {
        let t: Vec<f64> = (0..10_000).map(|k| k as f64).collect();
        let y = |k: usize| if k == 4321 { 5.0 } else { (k % 7) as f64 * 0.1 };
        let p = minmax(&t, y, 100);
        assert!(p.len() <= 202);
        assert!(p.iter().any(|q| q.1 == 5.0));
        let s = stride(10_000, 1500);
        assert!(s.len() <= 1501 && *s.last().unwrap() == 9_999);
    }

    #[test]
    fn ranges_are_never_empty() {
        let (a, b) = range([1.0, 1.0].into_iter());
        assert!(b > a);
        let (a, b) = range(std::iter::empty());
        assert!(b > a);
        assert_eq!(tick_fmt(0.0, 0.01)(&0.005), "0.005");
    }
}
