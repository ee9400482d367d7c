//! Eigenvalues of small dense nonsymmetric real matrices, in fixed buffers
//! (no allocation, `no_std`): balancing (Parlett-Reinsch), reduction to upper
//! Hessenberg form by stabilised elementary similarity transforms, and the
//! Francis double-shift QR iteration (the EISPACK `balanc`/`elmhes`/`hqr`
//! sequence, as in *Numerical Recipes*, 3rd ed., §11.6–11.7).
//!
//! nalgebra's `Schur` needs the dimension in the type (or an allocator);
//! the closed-loop matrices of [`crate::linearize`] have a size known only at
//! run time (2N or 4N states), hence this routine.

use crate::error::{Error, Result};
use crate::model::MAX_DOF;

/// Largest matrix dimension: four states per joint (position, velocity and
/// the velocity filter's two) for [`MAX_DOF`] joints.
pub const MAX_STATE: usize = 4 * MAX_DOF;

/// QR sweeps allowed for the whole matrix, per unit of `max(10, n)`, before
/// [`Error::NoConvergence`] (LAPACK's `dlahqr` budget: clustered eigenvalues,
/// such as the near-double poles of a critically damped loop, may take tens
/// of sweeps each).
const SWEEPS_PER_DIM: usize = 30;

/// A real `n × n` matrix (`n ≤` [`MAX_STATE`]) in a fixed row-major buffer.
#[derive(Clone, Debug, PartialEq)]
pub struct SquareMatrix {
    n: usize,
    a: [f64; MAX_STATE * MAX_STATE],
}

impl SquareMatrix {
    /// The `n × n` zero matrix; [`Error::OutOfRange`] unless `1 ≤ n ≤` [`MAX_STATE`].
    pub fn zeros(n: usize) -> Result<Self> {
        if n == 0 || n > MAX_STATE {
            return Err(Error::OutOfRange {
                what: "matrix dimension",
                value: n as f64,
                expected: "between 1 and 48 (4 × MAX_DOF)",
            });
        }
        Ok(Self {
            n,
            a: [0.0; MAX_STATE * MAX_STATE],
        })
    }

    /// From `n × n` row-major entries.
    pub fn from_row_slice(n: usize, rows: &[f64]) -> Result<Self> {
        let mut m = Self::zeros(n)?;
        crate::error::check_len("matrix entries", rows, n * n)?;
        m.a[..n * n].copy_from_slice(rows);
        Ok(m)
    }

    /// Dimension.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Make it the `n × n` zero matrix (same rules as [`SquareMatrix::zeros`]).
    pub fn reset(&mut self, n: usize) -> Result<()> {
        if n == 0 || n > MAX_STATE {
            return Err(Error::OutOfRange {
                what: "matrix dimension",
                value: n as f64,
                expected: "between 1 and 48 (4 × MAX_DOF)",
            });
        }
        self.n = n;
        self.a[..n * n].fill(0.0);
        Ok(())
    }

    /// Entry `(i, j)` (from 0).
    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.a[i * self.n + j]
    }

    /// Set entry `(i, j)` (from 0).
    #[inline]
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.a[i * self.n + j] = v;
    }

    /// The entries, row-major, `n²` of them.
    pub fn as_slice(&self) -> &[f64] {
        &self.a[..self.n * self.n]
    }

    /// `self = other` (dimension too), without a fresh buffer.
    pub fn copy_from(&mut self, other: &SquareMatrix) {
        self.n = other.n;
        let k = other.n * other.n;
        self.a[..k].copy_from_slice(&other.a[..k]);
    }
}

/// Eigenvalues `re + i·im` of a [`SquareMatrix`]; complex ones come in
/// conjugate pairs (positive imaginary part first).
#[derive(Clone, Debug, PartialEq)]
pub struct Spectrum {
    n: usize,
    re: [f64; MAX_STATE],
    im: [f64; MAX_STATE],
}

impl Default for Spectrum {
    fn default() -> Self {
        Self {
            n: 0,
            re: [0.0; MAX_STATE],
            im: [0.0; MAX_STATE],
        }
    }
}

impl Spectrum {
    /// Number of eigenvalues.
    pub fn len(&self) -> usize {
        self.n
    }
    /// Whether there are none (before the first [`eigenvalues`] call).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
    /// Eigenvalue `k` as `(re, im)`.
    pub fn get(&self, k: usize) -> (f64, f64) {
        (self.re[k], self.im[k])
    }
    /// Real parts.
    pub fn re(&self) -> &[f64] {
        &self.re[..self.n]
    }
    /// Imaginary parts.
    pub fn im(&self) -> &[f64] {
        &self.im[..self.n]
    }
    /// Largest modulus `max |λ|` (0 when empty).
    pub fn spectral_radius(&self) -> f64 {
        (0..self.n)
            .map(|k| libm::hypot(self.re[k], self.im[k]))
            .fold(0.0, f64::max)
    }
    /// The eigenvalue of largest real part (continuous time: the slowest or
    /// least stable pole).
    pub fn rightmost(&self) -> (f64, f64) {
        self.pick(|a, b| a.0 > b.0)
    }
    /// The eigenvalue of largest modulus (continuous time: the fastest pole).
    pub fn largest(&self) -> (f64, f64) {
        self.pick(|a, b| libm::hypot(a.0, a.1) > libm::hypot(b.0, b.1))
    }
    fn pick(&self, better: impl Fn((f64, f64), (f64, f64)) -> bool) -> (f64, f64) {
        let mut best = (f64::NAN, f64::NAN);
        for k in 0..self.n {
            let c = self.get(k);
            // Of a conjugate pair, report the member with im ≥ 0.
            if k == 0 || better(c, best) || (c.0 == best.0 && c.1 == -best.1 && c.1 > 0.0) {
                best = c;
            }
        }
        best
    }
}

/// The eigenvalues of `a` into `out`. `a` is overwritten (balanced, then
/// reduced to quasi-triangular form). No allocation.
///
/// # Errors
/// [`Error::NonFinite`] for a NaN or infinite entry; [`Error::NoConvergence`]
/// if the QR iteration does not deflate an eigenvalue within its sweep budget.
///
/// ```
/// use anat_core::eigen::{eigenvalues, Spectrum, SquareMatrix};
/// // A rotation by 90° scaled by 2: eigenvalues ±2i.
/// let mut a = SquareMatrix::from_row_slice(2, &[0.0, -2.0, 2.0, 0.0]).unwrap();
/// let mut s = Spectrum::default();
/// eigenvalues(&mut a, &mut s).unwrap();
/// assert!((s.spectral_radius() - 2.0).abs() < 1e-14);
/// assert!(s.re().iter().all(|r| r.abs() < 1e-14));
/// ```
pub fn eigenvalues(a: &mut SquareMatrix, out: &mut Spectrum) -> Result<()> {
    crate::error::check_finite("matrix", a.as_slice())?;
    let n = a.n;
    out.n = n;
    balance(a);
    hessenberg(a);
    hqr(a, out)
}

/// Parlett-Reinsch balancing by powers of 2 (exact in floating point): row
/// and column norms made comparable, so the QR iteration's rounding is
/// relative to the matrix's scale, not to its largest entry.
fn balance(m: &mut SquareMatrix) {
    const RADIX: f64 = 2.0;
    const SQRDX: f64 = RADIX * RADIX;
    let n = m.n;
    let mut done = false;
    // Each pass scales by powers of 2 towards balance; bounded for safety.
    let mut passes = 0;
    while !done && passes < 200 {
        done = true;
        passes += 1;
        for i in 0..n {
            let (mut r, mut c) = (0.0, 0.0);
            for j in 0..n {
                if j != i {
                    c += m.get(j, i).abs();
                    r += m.get(i, j).abs();
                }
            }
            if c != 0.0 && r != 0.0 {
                let mut g = r / RADIX;
                let mut f = 1.0;
                let s = c + r;
                while c < g {
                    f *= RADIX;
                    c *= SQRDX;
                }
                g = r * RADIX;
                while c > g {
                    f /= RADIX;
                    c /= SQRDX;
                }
                if (c + r) / f < 0.95 * s {
                    done = false;
                    let g = 1.0 / f;
                    for j in 0..n {
                        let v = m.get(i, j) * g;
                        m.set(i, j, v);
                    }
                    for j in 0..n {
                        let v = m.get(j, i) * f;
                        m.set(j, i, v);
                    }
                }
            }
        }
    }
}

/// Reduction to upper Hessenberg form by elimination with partial pivoting
/// (a similarity transform); the multipliers are not kept.
fn hessenberg(m: &mut SquareMatrix) {
    let n = m.n;
    for k in 1..n.saturating_sub(1) {
        let mut x: f64 = 0.0;
        let mut piv = k;
        for j in k..n {
            if m.get(j, k - 1).abs() > x.abs() {
                x = m.get(j, k - 1);
                piv = j;
            }
        }
        if piv != k {
            for j in (k - 1)..n {
                let t = m.get(piv, j);
                m.set(piv, j, m.get(k, j));
                m.set(k, j, t);
            }
            for j in 0..n {
                let t = m.get(j, piv);
                m.set(j, piv, m.get(j, k));
                m.set(j, k, t);
            }
        }
        if x != 0.0 {
            for i in (k + 1)..n {
                let mut y = m.get(i, k - 1);
                if y != 0.0 {
                    y /= x;
                    m.set(i, k - 1, 0.0);
                    for j in k..n {
                        let v = m.get(i, j) - y * m.get(k, j);
                        m.set(i, j, v);
                    }
                    for j in 0..n {
                        let v = m.get(j, k) + y * m.get(j, i);
                        m.set(j, k, v);
                    }
                }
            }
        }
    }
}

#[inline]
fn sign(a: f64, b: f64) -> f64 {
    if b >= 0.0 {
        a.abs()
    } else {
        -a.abs()
    }
}

/// Francis double-shift QR on an upper Hessenberg matrix (EISPACK `hqr`).
fn hqr(a: &mut SquareMatrix, out: &mut Spectrum) -> Result<()> {
    let n = a.n;
    let eps = f64::EPSILON;
    let mut anorm = 0.0;
    for i in 0..n {
        for j in i.saturating_sub(1)..n {
            anorm += a.get(i, j).abs();
        }
    }
    // `nn` is the last row of the active block; signed so it can pass 0.
    let mut nn = n as isize - 1;
    let mut t = 0.0;
    let budget = SWEEPS_PER_DIM * n.max(10);
    let mut total = 0usize;
    while nn >= 0 {
        let mut its = 0usize;
        loop {
            let nu = nn as usize;
            // Look for a negligible subdiagonal entry.
            let mut l = nu;
            while l > 0 {
                let mut s = a.get(l - 1, l - 1).abs() + a.get(l, l).abs();
                if s == 0.0 {
                    s = anorm;
                }
                if a.get(l, l - 1).abs() <= eps * s {
                    a.set(l, l - 1, 0.0);
                    break;
                }
                l -= 1;
            }
            let mut x = a.get(nu, nu);
            if l == nu {
                // One root.
                out.re[nu] = x + t;
                out.im[nu] = 0.0;
                nn -= 1;
                break;
            }
            let mut y = a.get(nu - 1, nu - 1);
            let mut w = a.get(nu, nu - 1) * a.get(nu - 1, nu);
            if l + 1 == nu {
                // Two roots.
                let p = 0.5 * (y - x);
                let q = p * p + w;
                let mut z = libm::sqrt(q.abs());
                x += t;
                if q >= 0.0 {
                    z = p + sign(z, p);
                    out.re[nu - 1] = x + z;
                    out.re[nu] = if z != 0.0 { x - w / z } else { x + z };
                    out.im[nu - 1] = 0.0;
                    out.im[nu] = 0.0;
                } else {
                    out.re[nu - 1] = x + p;
                    out.re[nu] = x + p;
                    out.im[nu - 1] = z;
                    out.im[nu] = -z;
                }
                nn -= 2;
                break;
            }
            if total >= budget {
                return Err(Error::NoConvergence {
                    what: "eigenvalues (QR iteration)",
                    iterations: total,
                });
            }
            if its > 0 && its.is_multiple_of(10) {
                // Exceptional shift, breaking cycles of the standard one.
                t += x;
                for i in 0..=nu {
                    let v = a.get(i, i) - x;
                    a.set(i, i, v);
                }
                let s = a.get(nu, nu - 1).abs() + a.get(nu - 1, nu - 2).abs();
                x = 0.75 * s;
                y = x;
                w = -0.4375 * s * s;
            }
            its += 1;
            total += 1;
            // Two consecutive small subdiagonal entries: start the sweep at m.
            let mut m = nu - 2;
            let (mut p, mut q, mut r, mut z);
            loop {
                z = a.get(m, m);
                r = x - z;
                let s = y - z;
                p = (r * s - w) / a.get(m + 1, m) + a.get(m, m + 1);
                q = a.get(m + 1, m + 1) - z - r - s;
                r = a.get(m + 2, m + 1);
                let s = p.abs() + q.abs() + r.abs();
                p /= s;
                q /= s;
                r /= s;
                if m == l {
                    break;
                }
                let u = a.get(m, m - 1).abs() * (q.abs() + r.abs());
                let v = p.abs() * (a.get(m - 1, m - 1).abs() + z.abs() + a.get(m + 1, m + 1).abs());
                if u <= eps * v {
                    break;
                }
                m -= 1;
            }
            for i in m..nu - 1 {
                a.set(i + 2, i, 0.0);
                if i != m {
                    a.set(i + 2, i - 1, 0.0);
                }
            }
            // The double QR step on rows and columns l..=nu.
            for k in m..nu {
                if k != m {
                    p = a.get(k, k - 1);
                    q = a.get(k + 1, k - 1);
                    r = if k + 1 != nu {
                        a.get(k + 2, k - 1)
                    } else {
                        0.0
                    };
                    x = p.abs() + q.abs() + r.abs();
                    if x != 0.0 {
                        p /= x;
                        q /= x;
                        r /= x;
                    }
                }
                let s = sign(libm::sqrt(p * p + q * q + r * r), p);
                if s != 0.0 {
                    if k == m {
                        if l != m {
                            let v = -a.get(k, k - 1);
                            a.set(k, k - 1, v);
                        }
                    } else {
                        a.set(k, k - 1, -s * x);
                    }
                    p += s;
                    x = p / s;
                    y = q / s;
                    z = r / s;
                    q /= p;
                    r /= p;
                    for j in k..=nu {
                        let mut pp = a.get(k, j) + q * a.get(k + 1, j);
                        if k + 1 != nu {
                            pp += r * a.get(k + 2, j);
                            let v = a.get(k + 2, j) - pp * z;
                            a.set(k + 2, j, v);
                        }
                        let v = a.get(k + 1, j) - pp * y;
                        a.set(k + 1, j, v);
                        let v = a.get(k, j) - pp * x;
                        a.set(k, j, v);
                    }
                    let mmin = if nu < k + 3 { nu } else { k + 3 };
                    for i in l..=mmin {
                        let mut pp = x * a.get(i, k) + y * a.get(i, k + 1);
                        if k + 1 != nu {
                            pp += z * a.get(i, k + 2);
                            let v = a.get(i, k + 2) - pp * r;
                            a.set(i, k + 2, v);
                        }
                        let v = a.get(i, k + 1) - pp * q;
                        a.set(i, k + 1, v);
                        let v = a.get(i, k) - pp;
                        a.set(i, k, v);
                    }
                }
            }
        }
    }
    Ok(())
}
