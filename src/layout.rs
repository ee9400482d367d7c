//! Figure layout computed from the data: where a legend box goes so that no
//! line runs under it, and the decades of a logarithmic axis with their
//! labels. Pure functions on numbers, so the plots' guarantees are testable.

/// A corner of the plotting area.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Corner {
    /// Top right.
    UpperRight,
    /// Top left.
    UpperLeft,
    /// Bottom right.
    LowerRight,
    /// Bottom left.
    LowerLeft,
}

impl Corner {
    /// In order of preference.
    pub const ALL: [Corner; 4] = [
        Corner::UpperRight,
        Corner::UpperLeft,
        Corner::LowerRight,
        Corner::LowerLeft,
    ];

    fn upper(self) -> bool {
        matches!(self, Corner::UpperRight | Corner::UpperLeft)
    }

    fn right(self) -> bool {
        matches!(self, Corner::UpperRight | Corner::LowerRight)
    }
}

/// Distance of the legend box from the plotting area's edges [px].
pub const INSET: f64 = 10.0;

/// A plotting area: its size [px] and the ranges its axes show (a log axis in
/// log10 units). Pixel y grows downwards from the top edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// Width [px].
    pub w: f64,
    /// Height [px].
    pub h: f64,
    /// x range shown (left, right).
    pub x: (f64, f64),
    /// y range shown (bottom, top).
    pub y: (f64, f64),
}

impl Frame {
    /// Pixel position of data point `p`.
    pub fn px(&self, p: (f64, f64)) -> (f64, f64) {
        (
            (p.0 - self.x.0) / (self.x.1 - self.x.0) * self.w,
            (self.y.1 - p.1) / (self.y.1 - self.y.0) * self.h,
        )
    }

    fn data_x(&self, px: f64) -> f64 {
        self.x.0 + px / self.w * (self.x.1 - self.x.0)
    }
}

/// A rectangle [px]: left, top, right, bottom.
pub type Rect = [f64; 4];

/// The legend box of size `dim` [px] at `corner`, [`INSET`] from the edges.
pub fn corner_rect(frame: &Frame, dim: (f64, f64), corner: Corner) -> Rect {
    let x0 = if corner.right() {
        frame.w - INSET - dim.0
    } else {
        INSET
    };
    let y0 = if corner.upper() {
        INSET
    } else {
        frame.h - INSET - dim.1
    };
    [x0, y0, x0 + dim.0, y0 + dim.1]
}

/// Whether the segment a–b meets the closed rectangle `r` (Liang–Barsky clip).
pub fn segment_meets(a: (f64, f64), b: (f64, f64), r: &Rect) -> bool {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - r[0]),
        (dx, r[2] - a.0),
        (-dy, a.1 - r[1]),
        (dy, r[3] - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return false;
            }
        } else {
            let t = q / p;
            if p < 0.0 {
                t0 = t0.max(t);
            } else {
                t1 = t1.min(t);
            }
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// Whether no line of `series` (polylines in data units; a single point is a
/// dot) comes within `ink` px of `r`.
pub fn is_clear(frame: &Frame, series: &[&[(f64, f64)]], r: &Rect, ink: f64) -> bool {
    let grown = [r[0] - ink, r[1] - ink, r[2] + ink, r[3] + ink];
    series.iter().all(|s| {
        let px: Vec<(f64, f64)> = s.iter().map(|&p| frame.px(p)).collect();
        match px.len() {
            0 => true,
            1 => !segment_meets(px[0], px[0], &grown),
            _ => px.windows(2).all(|w| !segment_meets(w[0], w[1], &grown)),
        }
    })
}

/// Where a legend goes and the y range that makes room for it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Placement {
    /// The corner.
    pub corner: Corner,
    /// The y range to show (the frame's, or extended).
    pub y: (f64, f64),
    /// The box [px, from the plotting area's top left].
    pub rect: Rect,
}

/// The extreme y values of `series` over x ∈ [xa, xb], lines interpolated at
/// the ends of the interval: (min, max), or None when nothing is there.
fn y_extent(series: &[&[(f64, f64)]], xa: f64, xb: f64) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut take = |y: f64| {
        lo = lo.min(y);
        hi = hi.max(y);
    };
    for s in series {
        if s.len() == 1 && (xa..=xb).contains(&s[0].0) {
            take(s[0].1);
        }
        for w in s.windows(2) {
            let (a, b) = if w[0].0 <= w[1].0 {
                (w[0], w[1])
            } else {
                (w[1], w[0])
            };
            if b.0 < xa || a.0 > xb {
                continue;
            }
            if b.0 == a.0 {
                take(a.1);
                take(b.1);
                continue;
            }
            let at = |x: f64| a.1 + (b.1 - a.1) * (x - a.0) / (b.0 - a.0);
            take(at(a.0.max(xa)));
            take(at(b.0.min(xb)));
        }
    }
    (lo <= hi).then_some((lo, hi))
}

/// Place a legend box of `dim` [px] so that no data line passes within `ink`
/// px of it (half the widest stroke or marker plus a gap): the first corner in
/// [`Corner::ALL`] order that is clear at the frame's ranges; if none is, the
/// corner that needs the smallest extension of the y range (the top for an
/// upper corner; the bottom for a lower one, only when `grow_down`) to leave
/// the box above (below) the data beneath it.
pub fn place_legend(
    frame: &Frame,
    series: &[&[(f64, f64)]],
    dim: (f64, f64),
    ink: f64,
    grow_down: bool,
) -> Placement {
    for c in Corner::ALL {
        let rect = corner_rect(frame, dim, c);
        if is_clear(frame, series, &rect, ink) {
            return Placement {
                corner: c,
                y: frame.y,
                rect,
            };
        }
    }
    // Fraction of the height the box and its gap take from the edge; a box
    // taller than most of the plot cannot be cleared (it then sits at 90 %).
    // One pixel more than the bare clearance, against rounding to pixels.
    let f = ((INSET + dim.1 + ink + 1.0) / frame.h).min(0.9);
    let span = frame.y.1 - frame.y.0;
    let mut best: Option<(f64, Placement)> = None;
    for c in Corner::ALL {
        if !c.upper() && !grow_down {
            continue;
        }
        let rect = corner_rect(frame, dim, c);
        let (xa, xb) = (frame.data_x(rect[0] - ink), frame.data_x(rect[2] + ink));
        let Some((lo, hi)) = y_extent(series, xa, xb) else {
            continue;
        };
        // Upper: (top' − hi) ≥ f (top' − bottom); lower likewise.
        let y = if c.upper() {
            (frame.y.0, ((hi - f * frame.y.0) / (1.0 - f)).max(frame.y.1))
        } else {
            (((lo - f * frame.y.1) / (1.0 - f)).min(frame.y.0), frame.y.1)
        };
        let cost = ((y.1 - y.0) - span) / span;
        if best.as_ref().is_none_or(|b| cost < b.0) {
            best = Some((cost, Placement { corner: c, y, rect }));
        }
    }
    best.map(|b| b.1).unwrap_or(Placement {
        corner: Corner::UpperRight,
        y: frame.y,
        rect: corner_rect(frame, dim, Corner::UpperRight),
    })
}

/// The decades 10^k, k from `lo` to `hi` (log10 units, integers).
pub fn decades(lo: i32, hi: i32) -> Vec<f64> {
    (lo..=hi).map(|k| 10f64.powi(k)).collect()
}

/// Light grid values 2·10^k … 9·10^k between the decades `lo` and `hi`.
pub fn decade_minors(lo: i32, hi: i32) -> Vec<f64> {
    (lo..hi)
        .flat_map(|k| (2..=9).map(move |m| m as f64 * 10f64.powi(k)))
        .collect()
}

/// Labels for the decades 10^lo … 10^hi, one style for the whole axis:
/// plain decimals ("0.001", "1", "100") when every exponent is within ±4,
/// powers of ten ("10⁻⁶", "10⁰", "10²") otherwise.
pub fn decade_labels(lo: i32, hi: i32) -> Vec<String> {
    let plain = lo >= -4 && hi <= 4;
    (lo..=hi)
        .map(|k| {
            if plain {
                if k >= 0 {
                    format!("1{}", "0".repeat(k as usize))
                } else {
                    format!("0.{}1", "0".repeat((-k - 1) as usize))
                }
            } else {
                const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
                let mut s = String::from("10");
                if k < 0 {
                    s.push('⁻');
                }
                for d in k.unsigned_abs().to_string().bytes() {
                    s.push(SUP[(d - b'0') as usize]);
                }
                s
            }
        })
        .collect()
}

/// The decade exponents (lo, hi) of a log axis holding every value in
/// [min, max] (both > 0), at least one decade apart.
pub fn decade_range(min: f64, max: f64) -> (i32, i32) {
    // Round away float noise first: log10(1e-4) is −3.9999999999999996.
    let snap = |v: f64| {
        let r = v.round();
        if (v - r).abs() < 1e-9 {
            r
        } else {
            v
        }
    };
    let lo = snap(min.log10()).floor() as i32;
    let hi = snap(max.log10()).ceil() as i32;
    (lo, hi.max(lo + 1))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> Frame {
        Frame {
            w: 600.0,
            h: 200.0,
            x: (0.0, 16.0),
            y: (-1.0, 1.0),
        }
    }

    /// Does any sample of the drawn lines, finely resampled, fall within
    /// `ink` px of the box? (Independent of the clip test above.)
    fn touches(frame: &Frame, series: &[&[(f64, f64)]], r: &Rect, ink: f64) -> bool {
        series.iter().any(|s| {
            s.windows(2).any(|w| {
                (0..=1000).any(|k| {
                    let t = k as f64 / 1000.0;
                    let p = (
                        w[0].0 + t * (w[1].0 - w[0].0),
                        w[0].1 + t * (w[1].1 - w[0].1),
                    );
                    let (x, y) = frame.px(p);
                    x >= r[0] - ink && x <= r[2] + ink && y >= r[1] - ink && y <= r[3] + ink
                })
            })
        })
    }

    #[test]
    fn segments_and_rectangles() {
        let r = [10.0, 10.0, 20.0, 20.0];
        assert!(segment_meets((0.0, 15.0), (30.0, 15.0), &r)); // through
        assert!(segment_meets((12.0, 12.0), (13.0, 13.0), &r)); // inside
        assert!(!segment_meets((0.0, 0.0), (30.0, 5.0), &r)); // above
        assert!(!segment_meets(
            (0.0, 25.0),
            (25.0, 0.0),
            &r.map(|v| v + 10.0)
        ));
        assert!(segment_meets((0.0, 30.0), (30.0, 0.0), &r)); // diagonal through
        assert!(!segment_meets((21.0, 0.0), (21.0, 30.0), &r)); // beside
    }

    #[test]
    fn an_empty_corner_is_found_and_is_really_empty() {
        // A line filling the top right and the whole left; only the bottom
        // right is free.
        let line: Vec<(f64, f64)> = (0..=160)
            .map(|k| {
                let t = k as f64 * 0.1;
                (t, if t < 8.0 { 0.0 } else { 0.9 })
            })
            .collect();
        let wall = [(0.5, -0.95), (0.5, 0.95), (1.0, 0.95)];
        let s: [&[(f64, f64)]; 2] = [&line, &wall];
        let f = frame();
        let p = place_legend(&f, &s, (150.0, 50.0), 4.0, true);
        assert_eq!(p.corner, Corner::LowerRight);
        assert_eq!(p.y, f.y, "no extension needed");
        assert!(!touches(&f, &s, &p.rect, 4.0));
        assert!(p.rect[2] <= f.w && p.rect[3] <= f.h && p.rect[0] >= 0.0);
    }

    #[test]
    fn with_no_empty_corner_the_range_grows_just_enough() {
        // A sine over the whole width touches every corner.
        let sine: Vec<(f64, f64)> = (0..=1600)
            .map(|k| {
                let t = k as f64 * 0.01;
                (t, 0.95 * (t * 1.3).sin())
            })
            .collect();
        let s: [&[(f64, f64)]; 1] = [&sine];
        let f = frame();
        for c in Corner::ALL {
            assert!(!is_clear(&f, &s, &corner_rect(&f, (150.0, 50.0), c), 4.0));
        }
        for grow_down in [false, true] {
            let p = place_legend(&f, &s, (150.0, 50.0), 4.0, grow_down);
            if !grow_down {
                assert!(matches!(p.corner, Corner::UpperRight | Corner::UpperLeft));
            }
            let g = Frame { y: p.y, ..f };
            assert!(!touches(&g, &s, &p.rect, 4.0), "{p:?}");
            // Just enough: 10 % less extension and the box is over data.
            let less = if p.y.1 > f.y.1 {
                (p.y.0, f.y.1 + 0.9 * (p.y.1 - f.y.1))
            } else {
                (f.y.0 - 0.9 * (f.y.0 - p.y.0), p.y.1)
            };
            assert!(touches(&Frame { y: less, ..f }, &s, &p.rect, 4.0));
        }
    }

    #[test]
    fn every_decade_is_labelled_in_one_style() {
        assert_eq!(decade_range(1e-4, 15.7), (-4, 2));
        assert_eq!(decade_range(0.5, 0.8), (-1, 0));
        assert_eq!(decade_range(1.0, 1.0), (0, 1));
        assert_eq!(
            decade_labels(-3, 1),
            ["0.001", "0.01", "0.1", "1", "10"].map(String::from)
        );
        assert_eq!(
            decade_labels(-6, 2),
            [
                "10⁻⁶", "10⁻⁵", "10⁻⁴", "10⁻³", "10⁻²", "10⁻¹", "10⁰", "10¹", "10²"
            ]
            .map(String::from)
        );
        let d = decades(-4, 2);
        assert_eq!(d.len(), 7);
        assert_eq!(d[0], 1e-4);
        assert_eq!(d[6], 100.0);
        let m = decade_minors(0, 1);
        assert_eq!(m.len(), 8);
        assert_eq!((m[0], m[7]), (2.0, 9.0));
    }
}
