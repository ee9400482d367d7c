//! The dynamic regressor: `τ = Y(q, q̇, q̈) π`, linear in the inertial and
//! drive parameters, for identification.
//!
//! `π` holds, per body in joint order (fixed links already lumped by the URDF
//! loader), the ten inertial parameters in Pinocchio's order and frame
//! (`Inertia::toDynamicParameters`):
//! `m, m c_x, m c_y, m c_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz`, the inertia about
//! the body frame's *origin*, in body axes; then, per joint, the viscous
//! coefficient, the Coulomb level and the armature. The Coulomb column is the
//! smooth sign the simulator uses ([`crate::friction::smooth_sign`]), so a plant
//! simulated with Coulomb friction is exactly in the model class.
//!
//! Column `10 i + k` is parameter `k` of body `i`; column `10 N + 3 j + t` is
//! drive parameter `t` (0 viscous, 1 Coulomb, 2 armature) of joint `j`.

use crate::data::Data;
use crate::error::{Error, Result};
use crate::friction::smooth_sign;
use crate::model::{Model, BASE};
use crate::spatial::{skew, Inertia, Motion};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// Inertial parameters per body.
pub const BODY_PARAMS: usize = 10;
/// Drive parameters per joint (viscous, Coulomb, armature).
pub const JOINT_PARAMS: usize = 3;

/// Number of columns of the regressor of an `n`-joint model, `13 n`.
pub const fn param_count(n: usize) -> usize {
    (BODY_PARAMS + JOINT_PARAMS) * n
}

/// Column of inertial parameter `k` (0–9) of body `i`.
pub const fn inertial_column(i: usize, k: usize) -> usize {
    BODY_PARAMS * i + k
}

/// Column of drive parameter `t` (0 viscous, 1 Coulomb, 2 armature) of joint `j`
/// in an `n`-joint model.
pub const fn drive_column(n: usize, j: usize, t: usize) -> usize {
    BODY_PARAMS * n + JOINT_PARAMS * j + t
}

/// The ten dynamic parameters of a rigid body, Pinocchio's
/// `Inertia::toDynamicParameters`: mass, first moment `m c` and the inertia about
/// the frame origin `I_c + m [c]×ᵀ[c]×`.
pub fn inertia_to_params(y: &Inertia) -> SVector<f64, BODY_PARAMS> {
    let h = y.com * y.mass;
    let c = &y.com;
    let io = y.rot_inertia + (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * y.mass;
    SVector::from([
        y.mass,
        h.x,
        h.y,
        h.z,
        io[(0, 0)],
        io[(0, 1)],
        io[(1, 1)],
        io[(0, 2)],
        io[(1, 2)],
        io[(2, 2)],
    ])
}

/// The inertia about the origin (body axes) held in a parameter vector.
pub fn params_origin_inertia(p: &SVector<f64, BODY_PARAMS>) -> Matrix3<f64> {
    Matrix3::new(p[4], p[5], p[7], p[5], p[6], p[8], p[7], p[8], p[9])
}

/// The rigid body of ten dynamic parameters (inverse of [`inertia_to_params`]).
/// Needs a positive, finite mass: the centre of mass is `h / m`.
pub fn params_to_inertia(p: &SVector<f64, BODY_PARAMS>) -> Result<Inertia> {
    crate::error::check_finite("dynamic parameters", p.as_slice())?;
    let m = p[0];
    if m <= 0.0 {
        return Err(Error::OutOfRange {
            what: "mass",
            value: m,
            expected: "> 0 to recover the centre of mass",
        });
    }
    let c = Vector3::new(p[1], p[2], p[3]) / m;
    let io = params_origin_inertia(p);
    let ic = io - (Matrix3::identity() * c.norm_squared() - c * c.transpose()) * m;
    Ok(Inertia::new(m, c, ic))
}

/// The 4×4 pseudo-inertia `J = [[Σ, h], [hᵀ, m]]`, `Σ = ½ tr(I) 𝟙 − I` (I about
/// the origin). The body is physically consistent iff `J ≻ 0` (Wensing et al.).
pub fn pseudo_inertia(p: &SVector<f64, BODY_PARAMS>) -> nalgebra::Matrix4<f64> {
    let io = params_origin_inertia(p);
    let sigma = Matrix3::identity() * (0.5 * io.trace()) - io;
    let mut j = nalgebra::Matrix4::zeros();
    j.fixed_view_mut::<3, 3>(0, 0).copy_from(&sigma);
    for r in 0..3 {
        j[(r, 3)] = p[1 + r];
        j[(3, r)] = p[1 + r];
    }
    j[(3, 3)] = p[0];
    j
}

/// The parameter vector `π` of a model, structured.
#[derive(Clone, Debug, PartialEq)]
pub struct Params<const N: usize> {
    /// Ten inertial parameters per body ([`inertia_to_params`]).
    pub inertial: [SVector<f64, BODY_PARAMS>; N],
    /// Viscous coefficients \[N·m·s/rad or N·s/m\].
    pub viscous: SVector<f64, N>,
    /// Coulomb levels \[N·m or N\].
    pub coulomb: SVector<f64, N>,
    /// Armatures \[kg·m² or kg\].
    pub armature: SVector<f64, N>,
}

impl<const N: usize> Params<N> {
    /// Number of parameters, `13 N`.
    pub const LEN: usize = param_count(N);

    /// The parameters of `model`.
    pub fn from_model(model: &Model<N>) -> Self {
        Self {
            inertial: core::array::from_fn(|i| inertia_to_params(&model.inertias[i])),
            viscous: model.damping,
            coulomb: model.coulomb,
            armature: model.armature,
        }
    }

    /// Parameter at column `col` of the regressor (`None` past the end).
    pub fn get(&self, col: usize) -> Option<f64> {
        if col < BODY_PARAMS * N {
            Some(self.inertial[col / BODY_PARAMS][col % BODY_PARAMS])
        } else if col < Self::LEN {
            let r = col - BODY_PARAMS * N;
            let j = r / JOINT_PARAMS;
            Some(match r % JOINT_PARAMS {
                0 => self.viscous[j],
                1 => self.coulomb[j],
                _ => self.armature[j],
            })
        } else {
            None
        }
    }

    /// Write `π` as a flat vector in column order; `out.len()` must be `13 N`.
    pub fn write_to(&self, out: &mut [f64]) -> Result<()> {
        crate::error::check_len("parameter vector", out, Self::LEN)?;
        for (col, o) in out.iter_mut().enumerate() {
            *o = self.get(col).unwrap_or(0.0);
        }
        Ok(())
    }

    /// From a flat vector in column order (`13 N` finite numbers).
    pub fn from_slice(pi: &[f64]) -> Result<Self> {
        crate::error::check_len("parameter vector", pi, Self::LEN)?;
        crate::error::check_finite("parameter vector", pi)?;
        let d = |j: usize, t: usize| pi[drive_column(N, j, t)];
        Ok(Self {
            inertial: core::array::from_fn(|i| SVector::from_fn(|k, _| pi[inertial_column(i, k)])),
            viscous: SVector::from_fn(|j, _| d(j, 0)),
            coulomb: SVector::from_fn(|j, _| d(j, 1)),
            armature: SVector::from_fn(|j, _| d(j, 2)),
        })
    }
}

impl<const N: usize> Model<N> {
    /// A copy of the model carrying the parameters `p` (same kinematics, limits,
    /// names and tip). Every body must be physically valid (mass > 0, inertia
    /// positive semi-definite and obeying the triangle inequality) and every
    /// drive parameter ≥ 0; otherwise the first offending body or joint is
    /// reported.
    pub fn with_params(&self, p: &Params<N>) -> Result<Self> {
        let mut m = self.clone();
        for i in 0..N {
            let y = params_to_inertia(&p.inertial[i]).map_err(|e| match e {
                Error::OutOfRange { value, .. } => Error::InvalidBody {
                    body: i,
                    reason: "mass must be > 0",
                    value,
                },
                other => other,
            })?;
            let spec = crate::model::BodySpec {
                name: self.names[i].clone(),
                parent: self.parents[i],
                joint: self.joints[i],
                placement: self.placements[i],
                inertia: y,
                limits: self.limits[i],
                damping: p.viscous[i],
                coulomb: p.coulomb[i],
            };
            crate::model::validate_body(i, &spec)?;
            m.inertias[i] = y;
        }
        m.principal_inertias = m.inertias.iter().all(|y| {
            let r = &y.rot_inertia;
            r[(0, 1)] == 0.0 && r[(0, 2)] == 0.0 && r[(1, 2)] == 0.0
        });
        m.damping = p.viscous;
        m.coulomb = p.coulomb;
        m.with_armature(p.armature)
    }
}

/// The regressor of one sample and its scratch (no allocation per call; build
/// once with [`Regressor::new`]).
#[derive(Clone, Debug)]
pub struct Regressor<const N: usize> {
    /// Per body, its block of `Y` transposed; see [`Regressor::inertial`].
    /// Private: the zero pattern is kept between calls.
    inertial: [SMatrix<f64, BODY_PARAMS, N>; N],
    /// Viscous columns (diagonal): `q̇_j`.
    pub viscous: SVector<f64, N>,
    /// Coulomb columns (diagonal): `smooth_sign(q̇_j, v_eps)`.
    pub coulomb: SVector<f64, N>,
    /// Armature columns (diagonal): `q̈_j`.
    pub armature: SVector<f64, N>,
    /// `axes[i][j]`: the motion axis of joint `j` (an ancestor of `i`, or `i`)
    /// expressed in body `i`'s frame.
    axes: [[Motion; N]; N],
    /// Parent array of the model the zero pattern was laid out for: columns
    /// off the support are never written, so they are cleared only when the
    /// topology changes.
    topology: Option<[usize; N]>,
}

impl<const N: usize> Default for Regressor<N> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const N: usize> Regressor<N> {
    /// Number of columns, `13 N`.
    pub const COLS: usize = param_count(N);

    /// Zeroed buffers.
    pub fn new() -> Self {
        Self {
            inertial: [SMatrix::zeros(); N],
            viscous: SVector::zeros(),
            coulomb: SVector::zeros(),
            armature: SVector::zeros(),
            axes: [[Motion::ZERO; N]; N],
            topology: None,
        }
    }

    /// The block of body `i`, transposed (10 × N: column `j` is joint `j`'s
    /// row of `Y` over the body's ten parameters). Columns of joints that do
    /// not support body `i` are zero. `None` past the last body.
    pub fn inertial(&self, i: usize) -> Option<&SMatrix<f64, BODY_PARAMS, N>> {
        self.inertial.get(i)
    }

    /// Entry `(row, col)` of `Y` (0 outside).
    pub fn get(&self, row: usize, col: usize) -> f64 {
        if row >= N {
            return 0.0;
        }
        if col < BODY_PARAMS * N {
            return self.inertial[col / BODY_PARAMS][(col % BODY_PARAMS, row)];
        }
        if col >= Self::COLS {
            return 0.0;
        }
        let r = col - BODY_PARAMS * N;
        if r / JOINT_PARAMS != row {
            return 0.0;
        }
        match r % JOINT_PARAMS {
            0 => self.viscous[row],
            1 => self.coulomb[row],
            _ => self.armature[row],
        }
    }

    /// Write row `row` of `Y` (`13 N` entries) into `out`.
    pub fn write_row(&self, row: usize, out: &mut [f64]) -> Result<()> {
        crate::error::check_len("regressor row", out, Self::COLS)?;
        if row >= N {
            return Err(Error::OutOfRange {
                what: "regressor row",
                value: row as f64,
                expected: "< the number of joints",
            });
        }
        for (col, o) in out.iter_mut().enumerate() {
            *o = self.get(row, col);
        }
        Ok(())
    }

    /// `Y π`.
    pub fn apply(&self, p: &Params<N>) -> SVector<f64, N> {
        let mut tau = self.viscous.component_mul(&p.viscous)
            + self.coulomb.component_mul(&p.coulomb)
            + self.armature.component_mul(&p.armature);
        for i in 0..N {
            tau += self.inertial[i].tr_mul(&p.inertial[i]);
        }
        tau
    }
}

/// `L(x)` with `L(x) ι = I x` for `ι = (I_xx, I_xy, I_yy, I_xz, I_yz, I_zz)`.
#[inline(always)]
fn inertia_map(x: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    SMatrix::<f64, 3, 6>::from_row_slice(&[
        x.x, x.y, 0.0, x.z, 0.0, 0.0, //
        0.0, x.x, x.y, 0.0, x.z, 0.0, //
        0.0, 0.0, 0.0, x.x, x.y, x.z,
    ])
}

/// `[ω]× L(ω)`, column by column: `ω × (∂(I ω)/∂ι_c)`.
#[inline(always)]
fn omega_cross_inertia_map(w: &Vector3<f64>) -> SMatrix<f64, 3, 6> {
    let (x, y, z) = (w.x, w.y, w.z);
    // Columns of L(ω): xx (x,0,0), xy (y,x,0), yy (0,y,0), xz (z,0,x),
    // yz (0,z,y), zz (0,0,z); each crossed with ω.
    SMatrix::<f64, 3, 6>::from_row_slice(&[
        0.0,
        -z * x,
        -z * y,
        y * x,
        y * y - z * z,
        y * z, //
        z * x,
        z * y,
        0.0,
        z * z - x * x,
        -x * y,
        -x * z, //
        -y * x,
        x * x - y * y,
        x * y,
        -y * z,
        x * z,
        0.0,
    ])
}

/// Fill `reg` with `Y(q, q̇, q̈)` (gravity included; `v_eps` the width of the
/// smooth Coulomb sign, as [`crate::SimConfig::coulomb_v_eps`]). Uses `data`'s
/// kinematic buffers (`li_m_i`, `v`, `a`). No allocation.
///
/// The body wrench is `f_i = Y_b(v_i, a_i) π_i`; joint `j`'s torque from it is
/// `⟨f_i, S_j⟩` with `S_j` carried into body `i`'s frame, so each body only needs
/// its ancestors' axes (Pinocchio carries the ten wrenches up instead).
pub fn regressor<'a, const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    reg: &'a mut Regressor<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
    a: &SVector<f64, N>,
    v_eps: f64,
) -> &'a Regressor<N> {
    if reg.topology != Some(model.parents) {
        reg.inertial = [SMatrix::zeros(); N];
        reg.topology = Some(model.parents);
    }
    let a0 = Motion::new(-model.gravity, Vector3::zeros());
    for i in 0..N {
        // The RNEA's forward step: placement, velocity, acceleration of body i.
        crate::rnea::forward_body_kinematics(model, data, i, q[i], v[i], a[i], &a0);
        let jk = &model.joints[i];
        let (li, vi, ai) = (data.li_m_i[i], data.v[i], data.a[i]);
        let p = model.parents[i];

        reg.axes[i][i] = jk.motion(1.0);
        let mut j = p;
        while j != BASE {
            reg.axes[i][j] = li.act_inv_motion(&reg.axes[p][j]);
            j = model.parents[j];
        }

        // The body regressor `f = Y_b π_i`: linear rows `[β, A, 0]`, angular
        // rows `[0, −[β]×, B]` with β = a_l + ω × v_l, A = [α]× + [ω]×², B ι =
        // I α + ω × (I ω). Row j of Y is `S_jᵀ Y_b`.
        let (w, aw) = (&vi.ang, &ai.ang);
        let beta = ai.lin + w.cross(&vi.lin);
        // Aᵀ = −[α]× + w wᵀ − |w|² 𝟙.
        let at = -skew(aw) + w * w.transpose() - Matrix3::identity() * w.norm_squared();
        let bm = inertia_map(aw) + omega_cross_inertia_map(w);
        let block = &mut reg.inertial[i];
        let mut j = i;
        loop {
            let s = &reg.axes[i][j];
            let h = at * s.lin + beta.cross(&s.ang);
            let r = bm.tr_mul(&s.ang);
            block.set_column(
                j,
                &SVector::<f64, BODY_PARAMS>::from([
                    s.lin.dot(&beta),
                    h.x,
                    h.y,
                    h.z,
                    r[0],
                    r[1],
                    r[2],
                    r[3],
                    r[4],
                    r[5],
                ]),
            );
            j = model.parents[j];
            if j == BASE {
                break;
            }
        }
    }
    reg.viscous = *v;
    reg.coulomb = SVector::from_fn(|j, _| smooth_sign(v[j], v_eps));
    reg.armature = *a;
    reg
}
