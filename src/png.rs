//! PNG backend with correct glyph placement and anti-aliased lines.
//!
//! plotters 0.3.7's `ab_glyph` text path draws every glyph at its advance
//! position but ignores the glyph's left bearing and baseline, so "10.21"
//! renders as "1 0.21"; this backend rasterises text itself with ab_glyph
//! (same embedded font). Its bitmap backend also draws lines and circles
//! aliased (every pixel fully on or off); this one strokes slanted lines,
//! polylines and circles with coverage from the pixel centre's distance to the
//! shape. Axis-aligned 1-px lines, rectangles, polygons and bitmaps are passed
//! through.

use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use plotters::prelude::BitMapBackend;
use plotters_backend::text_anchor::{HPos, VPos};
use plotters_backend::{
    BackendColor, BackendCoord, BackendStyle, BackendTextStyle, DrawingBackend, DrawingErrorKind,
};
use std::path::Path;

/// A PNG file backend (plotters' `BitMapBackend`) with fixed text rendering.
pub struct PngBackend<'a> {
    inner: BitMapBackend<'a>,
    font: FontRef<'static>,
    /// Coverage per pixel of the shape being stroked (reused, all zero
    /// between shapes), and the pixels it touched.
    cover: Vec<f32>,
    touched: Vec<u32>,
}

impl<'a> PngBackend<'a> {
    /// Draw into `path` at `size` pixels with `font` (TTF/OTF bytes).
    pub fn new(path: &'a Path, size: (u32, u32), font: &'static [u8]) -> Option<Self> {
        Some(Self {
            inner: BitMapBackend::new(path, size),
            font: FontRef::try_from_slice(font).ok()?,
            cover: vec![0.0; size.0 as usize * size.1 as usize],
            touched: Vec::new(),
        })
    }

    /// Raise the coverage of pixel (x, y) to `c` (the union of overlapping
    /// pieces of one shape is their maximum, so joints are not blended twice).
    fn cover_px(&mut self, x: i32, y: i32, c: f32) {
        let (w, h) = self.inner.get_size();
        if c <= 0.0 || x < 0 || y < 0 || x as u32 >= w || y as u32 >= h {
            return;
        }
        let i = y as u32 * w + x as u32;
        let slot = &mut self.cover[i as usize];
        if *slot == 0.0 {
            self.touched.push(i);
        }
        if c > *slot {
            *slot = c.min(1.0);
        }
    }

    /// Cover a round-capped segment of width `2 r`: a pixel's coverage is
    /// r + ½ − d for its centre's distance d to the segment, clamped to [0, 1].
    fn cover_segment(&mut self, a: (f32, f32), b: (f32, f32), r: f32) {
        // A long slanted segment's bounding box is mostly empty: cover it in
        // pieces of at most 8 px (the union of their capsules is the same).
        let len = (b.0 - a.0).hypot(b.1 - a.1);
        let pieces = (len / 8.0).ceil().max(1.0) as usize;
        for k in 0..pieces {
            let at = |t: f32| (a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1));
            let (t0, t1) = (k as f32 / pieces as f32, (k + 1) as f32 / pieces as f32);
            self.cover_piece(at(t0), at(t1), r);
        }
    }

    fn cover_piece(&mut self, a: (f32, f32), b: (f32, f32), r: f32) {
        let m = r + 1.0;
        let (x0, x1) = ((a.0.min(b.0) - m).floor(), (a.0.max(b.0) + m).ceil());
        let (y0, y1) = ((a.1.min(b.1) - m).floor(), (a.1.max(b.1) + m).ceil());
        let (dx, dy) = (b.0 - a.0, b.1 - a.1);
        let len2 = dx * dx + dy * dy;
        let reach2 = (r + 0.5) * (r + 0.5);
        for y in y0 as i32..=y1 as i32 {
            for x in x0 as i32..=x1 as i32 {
                let (px, py) = (x as f32 - a.0, y as f32 - a.1);
                let t = if len2 > 0.0 {
                    ((px * dx + py * dy) / len2).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let (ex, ey) = (px - t * dx, py - t * dy);
                let d2 = ex * ex + ey * ey;
                // Most of the box is out of reach: no root, no store.
                if d2 < reach2 {
                    self.cover_px(x, y, (r + 0.5 - d2.sqrt()).min(1.0));
                }
            }
        }
    }

    /// Blend the covered pixels in `color` once and clear the coverage.
    fn flush(&mut self, color: BackendColor) -> Result<(), Err<'a>> {
        let w = self.inner.get_size().0;
        let touched = std::mem::take(&mut self.touched);
        for &i in &touched {
            let c = std::mem::replace(&mut self.cover[i as usize], 0.0);
            self.inner.draw_pixel(
                ((i % w) as i32, (i / w) as i32),
                BackendColor {
                    alpha: color.alpha * c as f64,
                    rgb: color.rgb,
                },
            )?;
        }
        self.touched = touched;
        self.touched.clear();
        Ok(())
    }

    /// Stroke a polyline anti-aliased.
    fn stroke<S: BackendStyle>(
        &mut self,
        pts: impl IntoIterator<Item = BackendCoord>,
        style: &S,
    ) -> Result<(), Err<'a>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let r = 0.5 * style.stroke_width().max(1) as f32;
        let mut prev: Option<(f32, f32)> = None;
        for p in pts {
            let p = (p.0 as f32, p.1 as f32);
            self.cover_segment(prev.unwrap_or(p), p, r);
            prev = Some(p);
        }
        self.flush(color)
    }

    /// Width of `text` and the line height at `px`.
    fn layout(&self, text: &str, px: f32) -> (f32, f32, f32) {
        let f = self.font.as_scaled(PxScale::from(px));
        (
            text_width(&self.font, text, px),
            f.ascent(),
            f.ascent() - f.descent(),
        )
    }
}

/// Whether `p` is inside the polygon `v` (even-odd rule).
fn inside(v: &[(f32, f32)], p: (f32, f32)) -> bool {
    let mut c = false;
    let mut j = v.len() - 1;
    for i in 0..v.len() {
        let (a, b) = (v[i], v[j]);
        if (a.1 > p.1) != (b.1 > p.1) && p.0 < a.0 + (p.1 - a.1) * (b.0 - a.0) / (b.1 - a.1) {
            c = !c;
        }
        j = i;
    }
    c
}

/// Width [px] of `text` in `font` at `px` pixels per em, kerning included.
pub fn text_width(font: &FontRef<'_>, text: &str, px: f32) -> f32 {
    let f = font.as_scaled(PxScale::from(px));
    let mut w = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let g = f.glyph_id(c);
        if let Some(p) = prev {
            w += f.kern(p, g);
        }
        w += f.h_advance(g);
        prev = Some(g);
    }
    w
}

type Err<'a> = DrawingErrorKind<<BitMapBackend<'a> as DrawingBackend>::ErrorType>;

impl<'a> DrawingBackend for PngBackend<'a> {
    type ErrorType = <BitMapBackend<'a> as DrawingBackend>::ErrorType;

    fn get_size(&self) -> (u32, u32) {
        self.inner.get_size()
    }
    fn ensure_prepared(&mut self) -> Result<(), Err<'a>> {
        self.inner.ensure_prepared()
    }
    fn present(&mut self) -> Result<(), Err<'a>> {
        self.inner.present()
    }
    fn draw_pixel(&mut self, point: BackendCoord, color: BackendColor) -> Result<(), Err<'a>> {
        self.inner.draw_pixel(point, color)
    }
    fn draw_line<S: BackendStyle>(
        &mut self,
        from: BackendCoord,
        to: BackendCoord,
        style: &S,
    ) -> Result<(), Err<'a>> {
        if (from.0 == to.0 || from.1 == to.1) && style.stroke_width() == 1 {
            // Exact already (grid lines, ticks).
            return self.inner.draw_line(from, to, style);
        }
        self.stroke([from, to], style)
    }
    fn draw_rect<S: BackendStyle>(
        &mut self,
        upper_left: BackendCoord,
        bottom_right: BackendCoord,
        style: &S,
        fill: bool,
    ) -> Result<(), Err<'a>> {
        self.inner.draw_rect(upper_left, bottom_right, style, fill)
    }
    fn draw_path<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        path: I,
        style: &S,
    ) -> Result<(), Err<'a>> {
        self.stroke(path, style)
    }
    fn draw_circle<S: BackendStyle>(
        &mut self,
        center: BackendCoord,
        radius: u32,
        style: &S,
        fill: bool,
    ) -> Result<(), Err<'a>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        // Filled: r + ½ − d; outline of width w: w/2 + ½ − |d − r|.
        let (r, half) = (radius as f32, 0.5 * style.stroke_width().max(1) as f32);
        let m = (r + half + 1.0).ceil() as i32;
        for y in -m..=m {
            for x in -m..=m {
                let d = ((x * x + y * y) as f32).sqrt();
                let c = if fill {
                    r + 0.5 - d
                } else {
                    half + 0.5 - (d - r).abs()
                };
                self.cover_px(center.0 + x, center.1 + y, c.clamp(0.0, 1.0));
            }
        }
        self.flush(color)
    }
    fn fill_polygon<S: BackendStyle, I: IntoIterator<Item = BackendCoord>>(
        &mut self,
        vert: I,
        style: &S,
    ) -> Result<(), Err<'a>> {
        let v: Vec<BackendCoord> = vert.into_iter().collect();
        let (x0, x1) = v
            .iter()
            .fold((i32::MAX, i32::MIN), |a, p| (a.0.min(p.0), a.1.max(p.0)));
        let (y0, y1) = v
            .iter()
            .fold((i32::MAX, i32::MIN), |a, p| (a.0.min(p.1), a.1.max(p.1)));
        // Markers: coverage from 4 × 4 samples per pixel. Large areas (the 3-D
        // panes) are passed through; their edges lie under grid lines.
        if v.len() < 3 || x1 - x0 > 64 || y1 - y0 > 64 {
            return self.inner.fill_polygon(v, style);
        }
        let color = style.color();
        let pts: Vec<(f32, f32)> = v.iter().map(|p| (p.0 as f32, p.1 as f32)).collect();
        for y in y0..=y1 {
            for x in x0..=x1 {
                let mut n = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let p = (
                            x as f32 - 0.375 + 0.25 * sx as f32,
                            y as f32 - 0.375 + 0.25 * sy as f32,
                        );
                        n += usize::from(inside(&pts, p));
                    }
                }
                self.cover_px(x, y, n as f32 / 16.0);
            }
        }
        self.flush(color)
    }
    fn blit_bitmap(
        &mut self,
        pos: BackendCoord,
        size: (u32, u32),
        src: &[u8],
    ) -> Result<(), Err<'a>> {
        self.inner.blit_bitmap(pos, size, src)
    }

    fn estimate_text_size<TStyle: BackendTextStyle>(
        &self,
        text: &str,
        style: &TStyle,
    ) -> Result<(u32, u32), Err<'a>> {
        let (w, _, h) = self.layout(text, style.size() as f32);
        Ok((w.ceil() as u32, h.ceil() as u32))
    }

    fn draw_text<TStyle: BackendTextStyle>(
        &mut self,
        text: &str,
        style: &TStyle,
        pos: BackendCoord,
    ) -> Result<(), Err<'a>> {
        let color = style.color();
        if color.alpha == 0.0 {
            return Ok(());
        }
        let px = style.size() as f32;
        let (width, ascent, height) = self.layout(text, px);
        let anchor = style.anchor();
        let dx = match anchor.h_pos {
            HPos::Left => 0.0,
            HPos::Center => -width / 2.0,
            HPos::Right => -width,
        };
        let dy = match anchor.v_pos {
            VPos::Top => 0.0,
            VPos::Center => -height / 2.0,
            VPos::Bottom => -height,
        };
        let trans = style.transform();
        let font = self.font.clone();
        let f = font.as_scaled(PxScale::from(px));
        let mut caret = 0.0f32;
        let mut prev = None;
        let mut pixels: Vec<(i32, i32, f32)> = Vec::new();
        for c in text.chars() {
            let id = f.glyph_id(c);
            if let Some(p) = prev {
                caret += f.kern(p, id);
            }
            prev = Some(id);
            let glyph =
                id.with_scale_and_position(PxScale::from(px), point(caret + dx, ascent + dy));
            if let Some(outline) = f.outline_glyph(glyph) {
                let b = outline.px_bounds();
                outline.draw(|x, y, cov| {
                    if cov > 0.0 {
                        pixels.push((b.min.x as i32 + x as i32, b.min.y as i32 + y as i32, cov));
                    }
                });
            }
            caret += f.h_advance(id);
        }
        for (x, y, cov) in pixels {
            let (x, y) = trans.transform(x, y);
            self.inner.draw_pixel(
                (pos.0 + x, pos.1 + y),
                BackendColor {
                    alpha: color.alpha * cov.min(1.0) as f64,
                    rgb: color.rgb,
                },
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    static FONT: &[u8] = include_bytes!("assets/DejaVuSans.ttf");

    fn backend(name: &str) -> (std::path::PathBuf, PngBackend<'static>) {
        let p = std::env::temp_dir().join(format!("anat-png-{}-{name}.png", std::process::id()));
        let path: &'static Path = Box::leak(p.clone().into_boxed_path());
        (p, PngBackend::new(path, (40, 40), FONT).unwrap())
    }

    fn cov(b: &PngBackend, x: u32, y: u32) -> f32 {
        b.cover[(y * 40 + x) as usize]
    }

    #[test]
    fn a_horizontal_stroke_covers_whole_and_half_pixels() {
        // Width 2 centred on y = 10: rows 9–11 in continuous terms, so pixel
        // rows 10 (centre) fully, 9 and 11 half (their centres are 1 away).
        let (p, mut b) = backend("flat");
        b.cover_segment((10.0, 10.0), (30.0, 10.0), 1.0);
        assert_eq!(cov(&b, 20, 10), 1.0);
        assert_eq!(cov(&b, 20, 9), 0.5);
        assert_eq!(cov(&b, 20, 11), 0.5);
        assert_eq!(cov(&b, 20, 12), 0.0);
        drop(b);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn a_diagonal_stroke_is_anti_aliased_with_the_right_area() {
        // A 45° band of width 2 covers 2·√2 pixels per column.
        let (p, mut b) = backend("diag");
        b.cover_segment((0.0, 0.0), (39.0, 39.0), 1.0);
        let column: f32 = (0..40).map(|y| cov(&b, 20, y)).sum();
        assert!((column - 2.0 * 2f32.sqrt()).abs() < 0.15, "{column}");
        let partial = (0..40).filter(|&y| cov(&b, 20, y) > 0.0 && cov(&b, 20, y) < 1.0);
        assert!(partial.count() >= 2, "edges are graded, not on/off");
        drop(b);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn a_polygon_is_covered_by_its_area() {
        // A right triangle with legs of 20 px covers 200 px².
        let (p, mut b) = backend("tri");
        let pts: Vec<(f32, f32)> = vec![(5.0, 5.0), (25.0, 5.0), (5.0, 25.0)];
        let mut area = 0.0;
        for y in 0..40 {
            for x in 0..40 {
                let mut n = 0;
                for sy in 0..4 {
                    for sx in 0..4 {
                        let q = (
                            x as f32 - 0.375 + 0.25 * sx as f32,
                            y as f32 - 0.375 + 0.25 * sy as f32,
                        );
                        n += usize::from(inside(&pts, q));
                    }
                }
                area += n as f32 / 16.0;
            }
        }
        assert!((area - 200.0).abs() < 3.0, "{area}");
        let style = BackendColor {
            alpha: 1.0,
            rgb: (0, 0, 0),
        };
        b.fill_polygon([(5, 5), (25, 5), (5, 25)], &style).unwrap();
        assert!(b.touched.is_empty());
        drop(b);
        let _ = std::fs::remove_file(p);
    }

    #[test]
    fn stroking_blends_once_and_leaves_no_coverage_behind() {
        let (p, mut b) = backend("path");
        let style = BackendColor {
            alpha: 1.0,
            rgb: (0, 0, 0),
        };
        // A polyline folding back over itself: joints are covered twice.
        b.draw_path([(5, 5), (30, 20), (5, 35)], &style).unwrap();
        assert!(b.cover.iter().all(|&c| c == 0.0));
        assert!(b.touched.is_empty());
        drop(b);
        let _ = std::fs::remove_file(p);
    }
}
