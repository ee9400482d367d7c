//! Articulated-body algorithm: forward dynamics `q̈ = B⁻¹(τ − C q̇ − G)` in O(N).

use crate::data::DataOf;
use crate::dof::{Dof, DofAlloc, VecD};
use crate::model::{ModelOf, BASE};
use crate::spatial::{Force, Motion};
use nalgebra::{DefaultAllocator, Vector6};

#[inline(always)]
fn motion_of(v: &Vector6<f64>) -> Motion {
    Motion::new(
        v.fixed_rows::<3>(0).into_owned(),
        v.fixed_rows::<3>(3).into_owned(),
    )
}

#[inline(always)]
fn force_of(v: &Vector6<f64>) -> Force {
    Force::new(
        v.fixed_rows::<3>(0).into_owned(),
        v.fixed_rows::<3>(3).into_owned(),
    )
}

/// `X* I X⁻¹` for a 6×6 spatial inertia `[[A, B], [Bᵀ, C]]` given in the child
/// frame, `li = parent_M_child`: rotate the blocks, then shift by `p`
/// (`B' = B − A[p]`, `C' = C + [p]B' − Bᵀ[p]`) — about 60 % of the flops of
/// two dense 6×6 products.
#[inline(always)]
fn inertia_to_parent(
    li: &crate::spatial::Se3,
    ia: &nalgebra::Matrix6<f64>,
) -> nalgebra::Matrix6<f64> {
    let r = &li.rot;
    let rt = r.transpose();
    let a = r * ia.fixed_view::<3, 3>(0, 0) * rt;
    let b = r * ia.fixed_view::<3, 3>(0, 3) * rt;
    let c = r * ia.fixed_view::<3, 3>(3, 3) * rt;
    let px = crate::spatial::skew(&li.trans);
    let bp = b - a * px;
    let cp = c + px * bp - b.transpose() * px;
    let mut out = nalgebra::Matrix6::zeros();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&a);
    out.fixed_view_mut::<3, 3>(0, 3).copy_from(&bp);
    out.fixed_view_mut::<3, 3>(3, 0).copy_from(&bp.transpose());
    out.fixed_view_mut::<3, 3>(3, 3).copy_from(&cp);
    out
}

/// Index of `S` in `[linear; angular]` for axis-aligned joints.
#[inline(always)]
fn axis_column(j: &crate::joint::JointKind) -> Option<usize> {
    use crate::joint::JointKind as K;
    match j {
        K::PrismaticX => Some(0),
        K::PrismaticY => Some(1),
        K::PrismaticZ => Some(2),
        K::RevoluteX => Some(3),
        K::RevoluteY => Some(4),
        K::RevoluteZ => Some(5),
        K::Revolute(_) | K::Prismatic(_) => None,
    }
}

/// Forward dynamics of the rigid body (no friction): returns `q̈` (also in
/// `data.ddq`) such that `rnea(q, v, q̈) = τ`.
/// On a `DynModel` the vectors must have `model.dof()` entries;
/// [`crate::checked::try_aba`] checks them.
/// Where the mass matrix is singular the result means nothing (non-finite
/// or unbounded);
/// [`crate::checked::try_aba`] names the joint instead.
pub fn aba<'a, D: Dof>(
    model: &ModelOf<D>,
    data: &'a mut DataOf<D>,
    q: &VecD<D>,
    v: &VecD<D>,
    tau: &VecD<D>,
) -> &'a VecD<D>
where
    DefaultAllocator: DofAlloc<D>,
{
    // Pass 1: kinematics, velocity-product accelerations, bias forces.
    for i in 0..model.dof() {
        let jk = &model.joints[i];
        let li = jk.placement_at(&model.placements[i], q[i]);
        data.li_m_i[i] = li;
        let p = model.parents[i];
        let vi = if p == BASE {
            jk.motion(v[i])
        } else {
            li.act_inv_motion(&data.v[p]) + jk.motion(v[i])
        };
        data.v[i] = vi;
        data.a[i] = jk.cross_motion(&vi, v[i]); // c_i
        let y = &model.inertias[i];
        data.y_a[i] = y.matrix();
        data.p_a[i] = vi.cross_force(&y.mul_motion(&vi)).to_vector();
    }
    // Pass 2: articulated inertias, leaves to root.
    for i in (0..model.dof()).rev() {
        let jk = &model.joints[i];
        // Axis-aligned joints: S is a unit column, so U = I_A S is a column of
        // I_A and Sᵀ p is one component.
        let (u_vec, d, sp) = match axis_column(jk) {
            Some(k) => {
                let u_vec: Vector6<f64> = data.y_a[i].column(k).into_owned();
                (u_vec, u_vec[k], data.p_a[i][k])
            }
            None => {
                let s = jk.motion(1.0).to_vector();
                let u_vec = data.y_a[i] * s;
                (u_vec, s.dot(&u_vec), s.dot(&data.p_a[i]))
            }
        };
        let d = d + model.armature[i];
        let d_inv = if d > 0.0 { 1.0 / d } else { f64::INFINITY };
        let u = tau[i] - sp;
        data.u_a[i] = u_vec;
        data.d_inv[i] = d_inv;
        data.u[i] = u;
        let p = model.parents[i];
        if p != BASE {
            let ia = data.y_a[i] - u_vec * u_vec.transpose() * d_inv;
            let c = data.a[i].to_vector();
            let pa = data.p_a[i] + ia * c + u_vec * (u * d_inv);
            data.y_a[p] += inertia_to_parent(&data.li_m_i[i], &ia);
            let fp = data.li_m_i[i].act_force(&force_of(&pa));
            data.p_a[p] += fp.to_vector();
        }
    }
    // Pass 3: accelerations, root to leaves.
    let a0 = Motion::new(-model.gravity, nalgebra::Vector3::zeros());
    for i in 0..model.dof() {
        let jk = &model.joints[i];
        let p = model.parents[i];
        let ap = if p == BASE { a0 } else { data.a[p] };
        let ai = data.li_m_i[i].act_inv_motion(&ap) + data.a[i];
        let ai_v = ai.to_vector();
        let qdd = (data.u[i] - data.u_a[i].dot(&ai_v)) * data.d_inv[i];
        data.ddq[i] = qdd;
        data.a[i] = motion_of(&ai_v) + jk.motion(qdd);
    }
    &data.ddq
}
