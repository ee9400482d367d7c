//! Figures in the spirit of the paper's Figs. 5–7 (joint tracking, joint
//! errors, workspace tracking), a controller comparison and the sweep, each as
//! PNG and SVG. Text uses the embedded DejaVu Sans (no system font library).

use crate::error::{AppError, AppResult};
use crate::experiment::RunResult;
use crate::layout::{
    decade_labels, decade_minors, decade_range, decades, place_legend, Frame, Rect,
};
use crate::png::PngBackend;
use crate::report::num;
use ab_glyph::FontRef;
use plotters::coord::combinators::WithKeyPoints;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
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

/// One legend row: a label and the line (and marker) it stands for.
struct Entry {
    label: String,
    style: ShapeStyle,
    marker: Option<Marker>,
}

/// A marker: one of [`Marker::SHAPES`] shapes, its radius [px].
#[derive(Clone, Copy, Debug)]
struct Marker {
    shape: usize,
    r: i32,
}

impl Marker {
    /// Circle, square, triangle up, diamond, triangle down.
    const SHAPES: usize = 5;

    /// Vertices of the shape around (0, 0) at radius `r` (none: a circle).
    fn outline(shape: usize, r: f64) -> Option<Vec<(f64, f64)>> {
        let t = 0.8 * r;
        match shape % Self::SHAPES {
            0 => None,
            1 => Some(vec![(-t, -t), (t, -t), (t, t), (-t, t)]),
            2 => Some(vec![(0.0, -r), (r, t), (-r, t)]),
            3 => Some(vec![(0.0, -r), (r, 0.0), (0.0, r), (-r, 0.0)]),
            _ => Some(vec![(0.0, r), (r, -t), (-r, -t)]),
        }
    }

    /// Draw at pixel `c` of `area`, on a white halo so it stands out from
    /// the lines under it.
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        c: (i32, i32),
        color: RGBColor,
    ) -> DrawResult<DB> {
        for (r, style) in [
            (self.r as f64 + 1.5, WHITE.filled()),
            (self.r as f64, color.filled()),
        ] {
            match Self::outline(self.shape, r) {
                None => area.draw(&Circle::new(c, r.round() as u32, style))?,
                Some(v) => area.draw(&Polygon::new(
                    v.into_iter()
                        .map(|(x, y)| (c.0 + x.round() as i32, c.1 + y.round() as i32))
                        .collect::<Vec<_>>(),
                    style,
                ))?,
            }
        }
        Ok(())
    }
}

impl Entry {
    fn line(label: impl Into<String>, style: ShapeStyle) -> Self {
        Self {
            label: label.into(),
            style,
            marker: None,
        }
    }
}

/// A legend box: rows of a line sample and a label, `size`-point text.
struct Legend {
    entries: Vec<Entry>,
    size: u32,
}

const LEG_PAD: f64 = 8.0;
const LEG_SAMPLE: f64 = 28.0;

impl Legend {
    fn row(&self) -> f64 {
        self.size as f64 + 8.0
    }

    /// Width and height [px], from the embedded font's advances.
    fn dim(&self) -> (f64, f64) {
        let text = self
            .entries
            .iter()
            .map(|e| text_width(&e.label, self.size))
            .fold(0.0, f64::max);
        (
            3.0 * LEG_PAD + LEG_SAMPLE + text,
            LEG_PAD + self.row() * self.entries.len() as f64,
        )
    }

    /// Draw at `rect` [px] of `area` (a chart's plotting area).
    fn draw<DB: DrawingBackend>(
        &self,
        area: &DrawingArea<DB, Shift>,
        rect: Rect,
    ) -> DrawResult<DB> {
        let (x0, y0) = (rect[0].round() as i32, rect[1].round() as i32);
        let (x1, y1) = (rect[2].round() as i32, rect[3].round() as i32);
        area.draw(&Rectangle::new([(x0, y0), (x1, y1)], WHITE.filled()))?;
        area.draw(&Rectangle::new([(x0, y0), (x1, y1)], BLACK.mix(0.4)))?;
        let style = font(self.size).pos(Pos::new(HPos::Left, VPos::Center));
        for (k, e) in self.entries.iter().enumerate() {
            let y = (rect[1] + 0.5 * LEG_PAD + self.row() * (k as f64 + 0.5)).round() as i32;
            let xs = x0 + LEG_PAD as i32;
            let xe = xs + LEG_SAMPLE as i32;
            area.draw(&PathElement::new(vec![(xs, y), (xe, y)], e.style))?;
            if let Some(m) = e.marker {
                // At most the row's height, however big on the plot.
                let m = Marker {
                    r: m.r.min(self.size as i32 / 2),
                    ..m
                };
                let c = e.style.color.to_rgba();
                m.draw(area, ((xs + xe) / 2, y), RGBColor(c.0, c.1, c.2))?;
            }
            area.draw(&Text::new(
                e.label.clone(),
                (xe + LEG_PAD as i32, y),
                style.clone(),
            ))?;
        }
        Ok(())
    }
}

/// Width [px] of `text` in the embedded font at `size` points.
fn text_width(text: &str, size: u32) -> f64 {
    FontRef::try_from_slice(FONT)
        .map(|f| crate::png::text_width(&f, text, size as f32) as f64)
        .unwrap_or(0.6 * size as f64 * text.chars().count() as f64)
}

/// Margins of a time-series panel inside its cell [px]: top, bottom, left, right.
const PANEL_MARGIN: (i32, i32, i32, i32) = (12, 12, 12, 28);
const X_LABELS: u32 = 50;
const Y_LABELS: u32 = 78;

/// One line of a panel.
struct Line {
    pts: Vec<(f64, f64)>,
    style: ShapeStyle,
    label: String,
}

/// A time-series panel: lines over t, the legend placed where no line runs.
struct Panel {
    caption: Option<(String, u32)>,
    margin: (i32, i32, i32, i32),
    y_desc: String,
    lines: Vec<Line>,
    t1: f64,
    /// Base y range; the top (or bottom, with `grow_down`) may grow for the legend.
    y: (f64, f64),
    grow_down: bool,
    zero_line: bool,
    label_size: u32,
    legend_size: u32,
}

impl Panel {
    fn draw<DB: DrawingBackend>(&self, cell: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let (t, b, l, r) = self.margin;
        let mut area = cell.margin(t, b, l, r);
        if let Some((c, size)) = &self.caption {
            area = area.titled(c, font(*size))?;
        }
        let (w, h) = area.dim_in_pixel();
        let frame = Frame {
            w: w.saturating_sub(Y_LABELS) as f64,
            h: h.saturating_sub(X_LABELS) as f64,
            x: (0.0, self.t1),
            y: self.y,
        };
        let legend = Legend {
            entries: self
                .lines
                .iter()
                .map(|l| Entry::line(l.label.clone(), l.style))
                .collect(),
            size: self.legend_size,
        };
        let pts: Vec<&[(f64, f64)]> = self.lines.iter().map(|l| l.pts.as_slice()).collect();
        let ink = ink(self.lines.iter().map(|l| l.style.stroke_width));
        let place = place_legend(&frame, &pts, legend.dim(), ink, self.grow_down);
        let (lo, hi) = place.y;
        let mut chart = ChartBuilder::on(&area)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(0.0..self.t1, lo..hi)?;
        let yf = tick_fmt(lo, hi);
        chart
            .configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("t [s]")
            .y_desc(self.y_desc.clone())
            .label_style(font(self.label_size))
            .axis_desc_style(font(16))
            .y_label_formatter(&yf)
            .draw()?;
        if self.zero_line {
            chart.draw_series(LineSeries::new(
                [(0.0, 0.0), (self.t1, 0.0)],
                BLACK.mix(0.5),
            ))?;
        }
        for l in &self.lines {
            chart.draw_series(LineSeries::new(l.pts.iter().copied(), l.style))?;
        }
        legend.draw(&chart.plotting_area().strip_coord_spec(), place.rect)
    }
}

/// "RMS 10.2 mm, max 15.7 mm": three significant digits, as in the tables.
fn rms_max(rms: f64, max: f64, unit: &str) -> String {
    format!("RMS {} {unit}, max {} {unit}", num(rms, 3), num(max, 3))
}

/// Clearance a legend keeps from the lines [px]: half the widest stroke or
/// marker and a gap for rounding to pixels.
fn ink(widths: impl Iterator<Item = u32>) -> f64 {
    0.5 * widths.max().unwrap_or(1) as f64 + 3.0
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
            let qd: Vec<(f64, f64)> = idx
                .iter()
                .map(|&k| (r.t[k], r.q_d[k * n + i] * s))
                .collect();
            let q: Vec<(f64, f64)> = idx.iter().map(|&k| (r.t[k], r.q[k * n + i] * s)).collect();
            let y = range(qd.iter().chain(&q).map(|p| p.1));
            Panel {
                caption: Some((format!("joint {} ({})", i + 1, joint_kind(r, i)), 20)),
                margin: PANEL_MARGIN,
                y_desc: format!("q{} [{unit}]", i + 1),
                lines: vec![
                    Line {
                        pts: qd,
                        style: DESIRED.stroke_width(4),
                        label: "desired".into(),
                    },
                    Line {
                        pts: q,
                        style: MEASURED.stroke_width(2),
                        label: "measured".into(),
                    },
                ],
                t1,
                y,
                grow_down: true,
                zero_line: false,
                label_size: 15,
                legend_size: 15,
            }
            .draw(cell)?;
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
            let y = range(pts.iter().map(|p| p.1).chain([0.0]));
            Panel {
                caption: Some((
                    format!(
                        "joint {} — {}",
                        i + 1,
                        rms_max(r.metrics.joint_rms[i] * s, r.metrics.joint_max[i] * s, unit)
                    ),
                    20,
                )),
                margin: PANEL_MARGIN,
                y_desc: format!("e{} [{unit}]", i + 1),
                lines: vec![Line {
                    pts,
                    style: ERROR.stroke_width(1),
                    label: "error q_d − q".into(),
                }],
                t1,
                y,
                grow_down: true,
                zero_line: true,
                label_size: 15,
                legend_size: 15,
            }
            .draw(cell)?;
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
        // One polyline per path: the PNG backend strokes by coverage (no
        // polygon fill), so the second lap over the first cannot cancel out.
        let path3 = |pts: &[[f64; 3]], style: ShapeStyle| {
            PathElement::new(
                idx.iter()
                    .map(|&k| (mm(&pts[k], 0), mm(&pts[k], 2), mm(&pts[k], 1)))
                    .collect::<Vec<_>>(),
                style,
            )
        };
        chart.draw_series([path3(&r.x_d, DESIRED.stroke_width(2))])?;
        chart.draw_series([path3(&r.x, MEASURED.stroke_width(1))])?;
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
        // Outside the 3-D axes: the top left of the panel, under the caption.
        let legend = Legend {
            entries: vec![
                Entry::line("desired", DESIRED.stroke_width(2)),
                Entry::line("measured", MEASURED.stroke_width(1)),
            ],
            size: 15,
        };
        let (w, h) = legend.dim();
        legend.draw(&left, [24.0, 60.0, 24.0 + w, 60.0 + h])?;

        // Per axis, then the error norm.
        let rows = right.split_evenly((4, 1));
        let t1 = r.t.last().copied().unwrap_or(1.0);
        let margin = (8, 8, 8, 28);
        for (a, name) in ["x", "y", "z"].iter().enumerate() {
            let xd: Vec<(f64, f64)> = idx.iter().map(|&k| (r.t[k], mm(&r.x_d[k], a))).collect();
            let x: Vec<(f64, f64)> = idx.iter().map(|&k| (r.t[k], mm(&r.x[k], a))).collect();
            let y = range(xd.iter().chain(&x).map(|p| p.1));
            Panel {
                caption: None,
                margin,
                y_desc: format!("{name} [mm]"),
                lines: vec![
                    Line {
                        pts: xd,
                        style: DESIRED.stroke_width(4),
                        label: format!("{name} desired"),
                    },
                    Line {
                        pts: x,
                        style: MEASURED.stroke_width(2),
                        label: format!("{name} measured"),
                    },
                ],
                t1,
                y,
                grow_down: true,
                zero_line: false,
                label_size: 14,
                legend_size: 14,
            }
            .draw(&rows[a])?;
        }
        let (f, eu) = fine_unit(r.metrics.ws_max * 1e3, "mm");
        let err = |k: usize| {
            let (p, d) = (&r.x[k], &r.x_d[k]);
            1e3 * f * ((p[0] - d[0]).powi(2) + (p[1] - d[1]).powi(2) + (p[2] - d[2]).powi(2)).sqrt()
        };
        let pts = minmax(&r.t, err, 600);
        let (_, hi) = range(pts.iter().map(|p| p.1).chain([0.0]));
        Panel {
            caption: None,
            margin,
            y_desc: format!("|x − x_d| [{eu}]"),
            lines: vec![Line {
                pts,
                style: ERROR.stroke_width(1),
                label: format!(
                    "error: {}",
                    rms_max(r.metrics.ws_rms * 1e3 * f, r.metrics.ws_max * 1e3 * f, eu)
                ),
            }],
            t1,
            // A norm: the axis starts at 0 and only the top may grow.
            y: (0.0, hi),
            grow_down: false,
            zero_line: false,
            label_size: 14,
            legend_size: 14,
        }
        .draw(&rows[3])?;
        Ok(())
    }
}

/// A log10 y axis over whole decades for values in `[min, max]`, grown for
/// the legend: the key points are the decades (every one labelled), the
/// light lines 2–9 × each decade.
fn log_axis(lo: i32, hi: i32) -> WithKeyPoints<LogCoord<f64>> {
    (10f64.powi(lo)..10f64.powi(hi))
        .log_scale()
        .with_key_points(decades(lo, hi))
        .with_light_points(decade_minors(lo, hi))
}

/// The label of decade value `v` on an axis from 10^lo to 10^hi.
fn decade_fmt(lo: i32, hi: i32) -> impl Fn(&f64) -> String {
    let labels = decade_labels(lo, hi);
    move |v: &f64| {
        let k = v.log10().round() as i32;
        labels.get((k - lo) as usize).cloned().unwrap_or_default()
    }
}

/// Place a legend on a log axis: placement in log10 units, the grown end
/// rounded out to a whole decade.
fn place_on_log(
    frame_px: (f64, f64),
    x: (f64, f64),
    decades: (i32, i32),
    series: &[Vec<(f64, f64)>],
    legend: &Legend,
    ink: f64,
) -> ((i32, i32), Rect) {
    let logs: Vec<Vec<(f64, f64)>> = series
        .iter()
        .map(|s| s.iter().map(|p| (p.0, p.1.log10())).collect())
        .collect();
    let refs: Vec<&[(f64, f64)]> = logs.iter().map(|s| s.as_slice()).collect();
    let frame = Frame {
        w: frame_px.0,
        h: frame_px.1,
        x,
        y: (decades.0 as f64, decades.1 as f64),
    };
    let p = place_legend(&frame, &refs, legend.dim(), ink, true);
    (
        ((p.y.0 + 1e-9).floor() as i32, (p.y.1 - 1e-9).ceil() as i32),
        p.rect,
    )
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
        let max = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .fold(1e-6f64, f64::max);
        // Five decades under the largest error are enough; zeros sit there.
        let floor = (max * 1e-5).max(1e-7);
        let min = series
            .iter()
            .flat_map(|s| s.1.iter().map(|p| p.1))
            .filter(|v| *v > 0.0)
            .fold(max, f64::min)
            .max(floor);
        let (lo, hi) = decade_range(min, max);
        let clamp = 10f64.powi(lo);
        let series: Vec<(&RunResult, Vec<(f64, f64)>)> = series
            .into_iter()
            .map(|(r, pts)| (r, pts.into_iter().map(|(t, v)| (t, v.max(clamp))).collect()))
            .collect();
        let t1 = self
            .results
            .iter()
            .filter_map(|r| r.t.last().copied())
            .fold(1e-3, f64::max);
        // Lines that coincide (Slotine-Li and the hierarchical law track alike)
        // stay visible: the first controller is drawn last, on top, thinnest,
        // each earlier-drawn one wider, so it shows on both sides; and each
        // carries its own marker shape at times staggered between the lines.
        let n = series.len();
        let width = |k: usize| 2 + k as u32;
        let marker = |k: usize| Marker { shape: k, r: 6 };
        const MARKS: usize = 8;
        let mark_times = |k: usize| {
            (0..MARKS).map(move |j| t1 * (j as f64 + (k as f64 + 0.5) / n as f64) / MARKS as f64)
        };
        let legend = Legend {
            entries: series
                .iter()
                .enumerate()
                .map(|(k, (r, _))| Entry {
                    label: format!(
                        "{} (RMS {} mm)",
                        r.controller,
                        num(r.metrics.ws_rms * 1e3, 3)
                    ),
                    style: controller_color(r.controller, k).stroke_width(width(k)),
                    marker: Some(marker(k)),
                })
                .collect(),
            size: 16,
        };
        let area = root.margin(16, 16, 16, 16);
        let (w, h) = area.dim_in_pixel();
        let (xl, yl) = (46u32, 90u32);
        let pts: Vec<Vec<(f64, f64)>> = series.iter().map(|s| s.1.clone()).collect();
        let ink = ink((0..n).map(width).chain([2 * marker(0).r as u32 + 3]));
        let ((lo, hi), rect) = place_on_log(
            (w.saturating_sub(yl) as f64, h.saturating_sub(xl) as f64),
            (0.0, t1),
            (lo, hi),
            &pts,
            &legend,
            ink,
        );
        let mut chart = ChartBuilder::on(&area)
            .x_label_area_size(xl)
            .y_label_area_size(yl)
            .build_cartesian_2d(0.0..t1, log_axis(lo, hi))?;
        let yf = decade_fmt(lo, hi);
        chart
            .configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("t [s]")
            .y_desc("|x − x_d| [mm] (log scale)")
            .label_style(font(15))
            .axis_desc_style(font(17))
            .y_label_formatter(&yf)
            .draw()?;
        for (k, (r, pts)) in series.iter().enumerate().rev() {
            let c = controller_color(r.controller, k);
            chart.draw_series(LineSeries::new(
                pts.iter().copied(),
                c.stroke_width(width(k)),
            ))?;
        }
        let plot = chart.plotting_area().strip_coord_spec();
        let base = chart.plotting_area().get_base_pixel();
        for (k, (r, pts)) in series.iter().enumerate() {
            let c = controller_color(r.controller, k);
            for t in mark_times(k) {
                let i = pts
                    .partition_point(|p| p.0 < t)
                    .min(pts.len().saturating_sub(1));
                if let Some(&p) = pts.get(i) {
                    let px = chart.backend_coord(&p);
                    marker(k).draw(&plot, (px.0 - base.0, px.1 - base.1), c)?;
                }
            }
        }
        legend.draw(&plot, rect)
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
        let max = vals().fold(1e-6f64, f64::max);
        let min = vals().fold(max, f64::min);
        let (lo, hi) = decade_range(min, max);
        // Earlier series wider, so lines that coincide stay visible.
        let n = self.series.len();
        let width = |k: usize| 2 * (n - k) as u32;
        let pts: Vec<Vec<(f64, f64)>> = self
            .series
            .iter()
            .map(|s| s.points.iter().map(|p| (p.0, p.1 * 1e3)).collect())
            .collect();
        let legend = Legend {
            entries: self
                .series
                .iter()
                .enumerate()
                .map(|(k, s)| Entry {
                    label: s.controller.to_string(),
                    style: controller_color(s.controller, k).stroke_width(width(k)),
                    marker: Some(Marker {
                        shape: 0,
                        r: 2 + width(k) as i32,
                    }),
                })
                .collect(),
            size: 16,
        };
        let area = root.margin(16, 16, 16, 16);
        let (w, h) = area.dim_in_pixel();
        let (xl, yl) = (46u32, 90u32);
        // The widest line's marker: radius 2 + its width, a 1.5 px halo.
        let ink = (2 + width(0)) as f64 + 1.5 + 4.0;
        let ((lo, hi), rect) = place_on_log(
            (w.saturating_sub(yl) as f64, h.saturating_sub(xl) as f64),
            (m0, m1),
            (lo, hi),
            &pts,
            &legend,
            ink,
        );
        let mut chart = ChartBuilder::on(&area)
            .x_label_area_size(xl)
            .y_label_area_size(yl)
            .build_cartesian_2d(m0..m1, log_axis(lo, hi))?;
        let yf = decade_fmt(lo, hi);
        chart
            .configure_mesh()
            .light_line_style(GRID)
            .max_light_lines(2)
            .x_desc("plant mass and inertia mismatch [%]")
            .y_desc("workspace RMS error [mm] (log scale)")
            .label_style(font(15))
            .axis_desc_style(font(17))
            .y_label_formatter(&yf)
            .draw()?;
        for (k, (s, p)) in self.series.iter().zip(pts).enumerate() {
            let c = controller_color(s.controller, k);
            let w = width(k);
            chart.draw_series(LineSeries::new(p.clone(), c.stroke_width(w)))?;
            chart.draw_series(p.into_iter().map(|q| Circle::new(q, 2 + w, c.filled())))?;
        }
        legend.draw(&chart.plotting_area().strip_coord_spec(), rect)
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

/// One joint of a torque validation: label, unit, measured and predicted
/// torque over `t`, the error in % of RMS.
pub struct TorqueSeries {
    /// E.g. "joint 2 (revolute)".
    pub label: String,
    /// "N" or "N·m".
    pub unit: &'static str,
    /// Measured torque per sample.
    pub measured: Vec<f64>,
    /// Predicted torque per sample.
    pub predicted: Vec<f64>,
    /// RMS of predicted − measured as % of the measured RMS.
    pub percent: f64,
}

/// Measured against predicted torque per joint (`anat identify`).
struct TorqueValidation<'a> {
    t: &'a [f64],
    joints: &'a [TorqueSeries],
    title: &'a str,
}

impl Figure for TorqueValidation<'_> {
    fn size(&self) -> (u32, u32) {
        let (rows, cols) = grid_shape(self.joints.len());
        (if cols == 1 { 1100 } else { 1500 }, 80 + 300 * rows as u32)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let root = root.titled(self.title, font(26))?;
        let (rows, cols) = grid_shape(self.joints.len());
        let cells = root.split_evenly((rows, cols));
        let idx = stride(self.t.len(), 1500);
        let t1 = self.t.last().copied().unwrap_or(1.0);
        for (j, cell) in self.joints.iter().zip(&cells) {
            let pts =
                |v: &[f64]| -> Vec<(f64, f64)> { idx.iter().map(|&k| (self.t[k], v[k])).collect() };
            let (m, p) = (pts(&j.measured), pts(&j.predicted));
            let y = range(m.iter().chain(&p).map(|x| x.1));
            Panel {
                caption: Some((
                    format!("{}: error {} % of RMS", j.label, num(j.percent, 3)),
                    20,
                )),
                margin: PANEL_MARGIN,
                y_desc: format!("τ [{}]", j.unit),
                lines: vec![
                    Line {
                        pts: m,
                        style: DESIRED.stroke_width(4),
                        label: "measured".into(),
                    },
                    Line {
                        pts: p,
                        style: MEASURED.stroke_width(2),
                        label: "predicted".into(),
                    },
                ],
                t1,
                y,
                grow_down: true,
                zero_line: false,
                label_size: 15,
                legend_size: 15,
            }
            .draw(cell)?;
        }
        Ok(())
    }
}

/// File names [`plot_validation`] writes.
pub fn validation_file_names() -> Vec<String> {
    both("validation").to_vec()
}

/// `dir/validation.png` and `.svg`: measured against predicted torque per joint.
pub fn plot_validation(
    t: &[f64],
    joints: &[TorqueSeries],
    title: &str,
    dir: &Path,
) -> AppResult<Vec<PathBuf>> {
    save(&TorqueValidation { t, joints, title }, dir, "validation")
}

/// One law at one mismatch level along the trajectory, for [`plot_stability`].
pub struct StabilitySeries {
    /// Controller name.
    pub controller: &'static str,
    /// Time of each linearised point [s].
    pub t: Vec<f64>,
    /// Spectral radius of the transition Jacobian.
    pub rho: Vec<f64>,
    /// Largest real part of the continuous poles [1/s].
    pub slowest_re: Vec<f64>,
    /// Largest modulus of the continuous poles [1/s].
    pub fastest_abs: Vec<f64>,
}

struct Stability<'a> {
    series: &'a [StabilitySeries],
    title: &'a str,
}

impl Figure for Stability<'_> {
    fn size(&self) -> (u32, u32) {
        (1200, 80 + 3 * 330)
    }

    fn draw<DB: DrawingBackend>(&self, root: &DrawingArea<DB, Shift>) -> DrawResult<DB> {
        let root = root.titled(self.title, font(24))?;
        let cells = root.split_evenly((3, 1));
        let t1 = self
            .series
            .iter()
            .filter_map(|s| s.t.last().copied())
            .fold(1e-9, f64::max);
        // Earlier series wider, so lines that coincide stay visible.
        let n = self.series.len();
        let width = |k: usize| 1 + 2 * (n - k) as u32;
        type Pick = fn(&StabilitySeries) -> &Vec<f64>;
        let panels: [(&str, &str, Pick, bool); 3] = [
            (
                "spectral radius of the sampled loop (< 1: locally stable)",
                "ρ(Φ)",
                |s| &s.rho,
                false,
            ),
            (
                "slowest continuous pole (largest real part; < 0: stable)",
                "max Re λ [1/s]",
                |s| &s.slowest_re,
                true,
            ),
            (
                "fastest continuous pole (what the zero-order hold must tolerate)",
                "max |λ| [1/s]",
                |s| &s.fastest_abs,
                false,
            ),
        ];
        for (p, (caption, y_desc, pick, zero)) in panels.into_iter().enumerate() {
            let mut lines: Vec<Line> = self
                .series
                .iter()
                .enumerate()
                .map(|(k, s)| Line {
                    pts: minmax(&s.t, |i| pick(s)[i], 800),
                    style: controller_color(s.controller, k).stroke_width(width(k)),
                    label: s.controller.to_string(),
                })
                .collect();
            if p == 0 {
                lines.push(Line {
                    pts: vec![(0.0, 1.0), (t1, 1.0)],
                    style: BLACK.mix(0.6).stroke_width(1),
                    label: "ρ = 1 (stability limit)".into(),
                });
            }
            let mut y = range(lines.iter().flat_map(|l| l.pts.iter().map(|q| q.1)));
            if zero {
                y = (y.0.min(0.0), y.1.max(0.0));
            }
            Panel {
                caption: Some((caption.to_string(), 18)),
                margin: PANEL_MARGIN,
                y_desc: y_desc.to_string(),
                lines,
                t1,
                y,
                grow_down: false,
                zero_line: zero,
                label_size: 15,
                legend_size: 14,
            }
            .draw(&cells[p])?;
        }
        Ok(())
    }
}

/// The file names [`plot_stability`] writes for `stem`.
pub fn stability_file_names(stem: &str) -> Vec<String> {
    both(stem).to_vec()
}

/// `stem.png/svg`: spectral radius, slowest and fastest continuous pole over
/// the trajectory, one line per law.
pub fn plot_stability(
    series: &[StabilitySeries],
    dir: &Path,
    stem: &str,
    title: &str,
) -> AppResult<Vec<PathBuf>> {
    if series.iter().all(|s| s.t.len() < 2) {
        return Ok(Vec::new());
    }
    save(&Stability { series, title }, dir, stem)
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

    #[test]
    fn titles_have_three_significant_digits() {
        assert_eq!(
            rms_max(10.187_24, 15.728_3, "mm"),
            "RMS 10.2 mm, max 15.7 mm"
        );
        assert_eq!(
            rms_max(0.489_3, 0.000_787_6, "mrad"),
            "RMS 0.489 mrad, max 0.000788 mrad"
        );
        assert_eq!(rms_max(1.0, 123.456, "µm"), "RMS 1.00 µm, max 123 µm");
    }

    #[test]
    fn log_axis_labels_every_decade_of_the_comparison_range() {
        // The default run's errors span 1e-4 … 15.7 mm.
        let (lo, hi) = decade_range(1e-4, 15.7);
        let f = decade_fmt(lo, hi);
        let labels: Vec<String> = decades(lo, hi).iter().map(&f).collect();
        assert_eq!(
            labels,
            ["0.0001", "0.001", "0.01", "0.1", "1", "10", "100"].map(String::from)
        );
    }

    #[test]
    fn legend_size_grows_with_its_text() {
        let short = Legend {
            entries: vec![Entry::line("a", BLACK.stroke_width(1))],
            size: 15,
        };
        let long = Legend {
            entries: vec![
                Entry::line("a much longer label", BLACK.stroke_width(1)),
                Entry::line("b", BLACK.stroke_width(1)),
            ],
            size: 15,
        };
        let (ws, hs) = short.dim();
        let (wl, hl) = long.dim();
        assert!(wl > ws + 100.0, "{ws} {wl}");
        assert_eq!(hl - hs, long.row());
    }
}
