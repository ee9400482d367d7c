//! Composite rigid-body algorithm: the joint-space mass matrix `B(q)`.
//!
//! Done in the base frame (as Pinocchio does): composite inertias then add up
//! without any transform, and `B_ji = S_jᵀ (Y_i S_i)` is a 6-term dot product
//! instead of a chain of wrench transforms up the tree.

use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, MatD, VecD};
use crate::kinematics::forward_kinematics;
use crate::model::{ModelOf, BASE};
use crate::spatial::{Inertia, Se3};
use nalgebra::{DefaultAllocator, Matrix3, Vector3};

/// A spatial inertia about the base origin: mass, first moment `h = m c`, and
/// the 6 unique entries of the rotational inertia about the origin. Additive,
/// so composites are sums. Plain scalars: the 3×3 temporaries of a matrix
/// type cost more shuffles than arithmetic here.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct OriginInertia {
    pub(crate) m: f64,
    pub(crate) h: [f64; 3],
    /// xx, yy, zz, xy, xz, yz.
    pub(crate) io: [f64; 6],
}

impl OriginInertia {
    /// Body inertia `y` (body frame, about its com) in the base frame, for the
    /// body at pose `o`.
    #[inline(always)]
    pub(crate) fn new<const PRINCIPAL: bool>(o: &Se3, y: &Inertia) -> Self {
        let r = &o.rot;
        let (r00, r01, r02) = (r[(0, 0)], r[(0, 1)], r[(0, 2)]);
        let (r10, r11, r12) = (r[(1, 0)], r[(1, 1)], r[(1, 2)]);
        let (r20, r21, r22) = (r[(2, 0)], r[(2, 1)], r[(2, 2)]);
        let (px, py, pz) = (y.com.x, y.com.y, y.com.z);
        let cx = r00 * px + r01 * py + r02 * pz + o.trans.x;
        let cy = r10 * px + r11 * py + r12 * pz + o.trans.y;
        let cz = r20 * px + r21 * py + r22 * pz + o.trans.z;
        let i = &y.rot_inertia;
        let (ixx, iyy, izz) = (i[(0, 0)], i[(1, 1)], i[(2, 2)]);
        let (ixy, ixz, iyz) = (i[(0, 1)], i[(0, 2)], i[(1, 2)]);
        // T = R I, then R I Rᵀ by its unique entries.
        let t = |ra0: f64, ra1: f64, ra2: f64| {
            (
                ra0 * ixx + ra1 * ixy + ra2 * ixz,
                ra0 * ixy + ra1 * iyy + ra2 * iyz,
                ra0 * ixz + ra1 * iyz + ra2 * izz,
            )
        };
        // Principal axes (off-diagonals exactly 0, as many URDFs give): T = R D,
        // a third of the products.
        let d = |ra0: f64, ra1: f64, ra2: f64| (ra0 * ixx, ra1 * iyy, ra2 * izz);
        let ((t00, t01, t02), (t10, t11, t12), (t20, t21, t22)) = if PRINCIPAL {
            (d(r00, r01, r02), d(r10, r11, r12), d(r20, r21, r22))
        } else {
            (t(r00, r01, r02), t(r10, r11, r12), t(r20, r21, r22))
        };
        let m = y.mass;
        let (hx, hy, hz) = (m * cx, m * cy, m * cz);
        // Parallel axis: + m(|c|² 1 − c cᵀ), i.e. diagonal + m(c_b² + c_c²).
        OriginInertia {
            m,
            h: [hx, hy, hz],
            io: [
                t00 * r00 + t01 * r01 + t02 * r02 + hy * cy + hz * cz,
                t10 * r10 + t11 * r11 + t12 * r12 + hx * cx + hz * cz,
                t20 * r20 + t21 * r21 + t22 * r22 + hx * cx + hy * cy,
                t00 * r10 + t01 * r11 + t02 * r12 - hx * cy,
                t00 * r20 + t01 * r21 + t02 * r22 - hx * cz,
                t10 * r20 + t11 * r21 + t12 * r22 - hy * cz,
            ],
        }
    }

    #[inline(always)]
    pub(crate) fn add(&mut self, o: &OriginInertia) {
        self.m += o.m;
        for k in 0..3 {
            self.h[k] += o.h[k];
        }
        for k in 0..6 {
            self.io[k] += o.io[k];
        }
    }

    /// `Y s` as a force `[lin; ang]`: `(m v − h × ω, I ω + h × v)`.
    #[inline(always)]
    pub(crate) fn mul_motion(&self, s: &[f64; 6]) -> [f64; 6] {
        let [vx, vy, vz, wx, wy, wz] = *s;
        let [hx, hy, hz] = self.h;
        let [xx, yy, zz, xy, xz, yz] = self.io;
        let m = self.m;
        [
            m * vx - (hy * wz - hz * wy),
            m * vy - (hz * wx - hx * wz),
            m * vz - (hx * wy - hy * wx),
            xx * wx + xy * wy + xz * wz + (hy * vz - hz * vy),
            xy * wx + yy * wy + yz * wz + (hz * vx - hx * vz),
            xz * wx + yz * wy + zz * wz + (hx * vy - hy * vx),
        ]
    }
}

#[inline(always)]
fn dot6(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) + (a[3] * b[3] + a[4] * b[4] + a[5] * b[5])
}

/// A joint axis in base coordinates: a column of `R` for axis-aligned joints.
#[inline(always)]
pub(crate) fn world_axis(j: &crate::joint::JointKind, r: &Matrix3<f64>) -> Vector3<f64> {
    use crate::joint::JointKind as K;
    match j {
        K::RevoluteX | K::PrismaticX => r.column(0).into_owned(),
        K::RevoluteY | K::PrismaticY => r.column(1).into_owned(),
        K::RevoluteZ | K::PrismaticZ => r.column(2).into_owned(),
        K::Revolute(a) | K::Prismatic(a) => r * a,
    }
}

/// Mass matrix `B(q)` including the armature (symmetric, both triangles),
/// written to and returned from `data.mass_matrix`. Runs forward kinematics.
/// On a `DynModel` the vectors must have `model.dof()` entries;
/// [`crate::checked::try_crba`] checks them.
pub fn crba<'a, D: Dof>(model: &ModelOf<D>, data: &'a mut DataOf<D>, q: &VecD<D>) -> &'a MatD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    forward_kinematics(model, data, q);
    // One branch per call, not per body.
    if model.principal_inertias {
        composite::<D, true>(model, data);
    } else {
        composite::<D, false>(model, data);
    }
    &data.mass_matrix
}

/// The CRBA proper, from the poses in `data`. Out of line: inlining both
/// instances into `crba` measured slower.
#[inline(never)]
fn composite<D: Dof, const PRINCIPAL: bool>(model: &ModelOf<D>, data: &mut DataOf<D>)
where
    DefaultAllocator: DofAlloc<D>,
{
    let n = model.dof();
    // Scratch in `data`: a DynData must not allocate per call.
    let yc = data.crb_origin.as_mut();
    let s_w = data.s_world.as_mut();
    for i in 0..n {
        let o = &data.o_m_i[i];
        yc[i] = OriginInertia::new::<PRINCIPAL>(o, &model.inertias[i]);
        let a = world_axis(&model.joints[i], &o.rot);
        s_w[i] = if model.joints[i].is_revolute() {
            let l = o.trans.cross(&a);
            [l.x, l.y, l.z, a.x, a.y, a.z]
        } else {
            [a.x, a.y, a.z, 0.0, 0.0, 0.0]
        };
    }
    let b = &mut data.mass_matrix;
    for i in (0..n).rev() {
        let f = yc[i].mul_motion(&s_w[i]);
        b[(i, i)] = dot6(&f, &s_w[i]) + model.armature[i];
        // Zero the row first: bodies off i's ancestor path do not couple.
        for j in 0..i {
            b[(i, j)] = 0.0;
            b[(j, i)] = 0.0;
        }
        let mut j = model.parents[i];
        while j != BASE {
            let mji = dot6(&f, &s_w[j]);
            b[(j, i)] = mji;
            b[(i, j)] = mji;
            j = model.parents[j];
        }
        let p = model.parents[i];
        if p != BASE {
            let yi = yc[i];
            yc[p].add(&yi);
        }
    }
}
