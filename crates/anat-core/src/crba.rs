//! Composite rigid-body algorithm: the joint-space mass matrix `B(q)`.
//!
//! Done in the base frame (as Pinocchio does): composite inertias then add up
//! without any transform, and `B_ji = S_jᵀ (Y_i S_i)` is a 6-term dot product
//! instead of a chain of wrench transforms up the tree.

use crate::data::Data;
use crate::kinematics::forward_kinematics;
use crate::model::{Model, BASE};
use crate::spatial::{Force, Motion};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

/// A spatial inertia about the base origin: mass, first moment `h = m c`, and
/// rotational inertia about the origin. Additive, so composites are sums.
#[derive(Clone, Copy, Debug)]
pub(crate) struct OriginInertia {
    m: f64,
    h: Vector3<f64>,
    io: Matrix3<f64>,
}

impl OriginInertia {
    #[inline(always)]
    fn mul_motion(&self, s: &Motion) -> Force {
        Force::new(
            s.lin * self.m - self.h.cross(&s.ang),
            self.io * s.ang + self.h.cross(&s.lin),
        )
    }
}

/// A joint axis in base coordinates: a column of `R` for axis-aligned joints.
#[inline(always)]
fn world_axis(j: &crate::joint::JointKind, r: &Matrix3<f64>) -> Vector3<f64> {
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
pub fn crba<'a, const N: usize>(
    model: &Model<N>,
    data: &'a mut Data<N>,
    q: &SVector<f64, N>,
) -> &'a SMatrix<f64, N, N> {
    forward_kinematics(model, data, q);
    let mut yc = [OriginInertia {
        m: 0.0,
        h: Vector3::zeros(),
        io: Matrix3::zeros(),
    }; N];
    let mut s_w = [Motion::ZERO; N];
    for i in 0..N {
        let o = &data.o_m_i[i];
        let y = &model.inertias[i];
        let c = o.rot * y.com + o.trans;
        // R I Rᵀ by its 6 unique entries, plus m(|c|² 1 − c cᵀ) (parallel axis).
        let t = o.rot * y.rot_inertia;
        let r = &o.rot;
        let e = |a: usize, b: usize| {
            t[(a, 0)] * r[(b, 0)] + t[(a, 1)] * r[(b, 1)] + t[(a, 2)] * r[(b, 2)]
        };
        let (xx, yy, zz, xy, xz, yz) = (e(0, 0), e(1, 1), e(2, 2), e(0, 1), e(0, 2), e(1, 2));
        let m = y.mass;
        let mc = c * m;
        let c2 = c.norm_squared() * m;
        let (ixy, ixz, iyz) = (xy - mc.x * c.y, xz - mc.x * c.z, yz - mc.y * c.z);
        let io = Matrix3::new(
            xx + c2 - mc.x * c.x,
            ixy,
            ixz,
            ixy,
            yy + c2 - mc.y * c.y,
            iyz,
            ixz,
            iyz,
            zz + c2 - mc.z * c.z,
        );
        yc[i] = OriginInertia { m, h: mc, io };
        let axis = world_axis(&model.joints[i], &o.rot);
        s_w[i] = if model.joints[i].is_revolute() {
            Motion::new(o.trans.cross(&axis), axis)
        } else {
            Motion::new(axis, Vector3::zeros())
        };
    }
    for i in (0..N).rev() {
        let f = yc[i].mul_motion(&s_w[i]);
        data.mass_matrix[(i, i)] = f.dot(&s_w[i]) + model.armature[i];
        // Zero the row first: bodies off i's ancestor path do not couple.
        for j in 0..i {
            data.mass_matrix[(i, j)] = 0.0;
            data.mass_matrix[(j, i)] = 0.0;
        }
        let mut j = model.parents[i];
        while j != BASE {
            let mji = f.dot(&s_w[j]);
            data.mass_matrix[(j, i)] = mji;
            data.mass_matrix[(i, j)] = mji;
            j = model.parents[j];
        }
        let p = model.parents[i];
        if p != BASE {
            let yi = yc[i];
            let yp = &mut yc[p];
            yp.m += yi.m;
            yp.h += yi.h;
            yp.io += yi.io;
        }
    }
    &data.mass_matrix
}
