//! Forward kinematics, the tip Jacobian and `J̇·q̇`.

use crate::data::Data;
use crate::model::{Model, BASE};
use crate::spatial::{Motion, Se3};
use nalgebra::{SMatrix, SVector, Vector3, Vector6};

/// Poses of every body and of the tip: fills `li_m_i`, `o_m_i`, `o_m_tip`.
pub fn forward_kinematics<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) {
    for i in 0..N {
        let li = model.joints[i].placement_at(&model.placements[i], q[i]);
        data.li_m_i[i] = li;
        let p = model.parents[i];
        data.o_m_i[i] = if p == BASE {
            li
        } else {
            data.o_m_i[p].compose(&li)
        };
    }
    data.o_m_tip = tip_in_base(model, data);
}

#[inline]
fn tip_in_base<const N: usize>(model: &Model<N>, data: &Data<N>) -> Se3 {
    let t = &model.tip;
    if t.body == BASE {
        t.placement
    } else {
        data.o_m_i[t.body].compose(&t.placement)
    }
}

/// Pose of the tip in the base frame, as a 4×4 homogeneous matrix.
pub fn tip_pose<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) -> nalgebra::Matrix4<f64> {
    forward_kinematics(model, data, q);
    data.o_m_tip.to_homogeneous()
}

/// Tip position in the base frame \[m\].
pub fn tip_position<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) -> Vector3<f64> {
    forward_kinematics(model, data, q);
    data.o_m_tip.trans
}

/// Geometric Jacobian of the tip (6×N, base axes at the tip origin — Pinocchio's
/// `LOCAL_WORLD_ALIGNED` — linear rows first). Runs forward kinematics; fills
/// `data.jacobian` and returns a reference to it.
pub fn jacobian<'a, const N: usize>(
    model: &Model<N>,
    data: &'a mut Data<N>,
    q: &SVector<f64, N>,
) -> &'a SMatrix<f64, 6, N> {
    forward_kinematics(model, data, q);
    jacobian_from_poses(model, data);
    &data.jacobian
}

/// The Jacobian from the poses already in `data` (after [`forward_kinematics`]).
pub fn jacobian_from_poses<const N: usize>(model: &Model<N>, data: &mut Data<N>) {
    let p_tip = data.o_m_tip.trans;
    for j in 0..N {
        let mut col = Vector6::zeros();
        if model.supports_tip[j] {
            let o = &data.o_m_i[j];
            let axis = o.rot * model.joints[j].axis();
            if model.joints[j].is_revolute() {
                let lin = axis.cross(&(p_tip - o.trans));
                col = Vector6::new(lin.x, lin.y, lin.z, axis.x, axis.y, axis.z);
            } else {
                col = Vector6::new(axis.x, axis.y, axis.z, 0.0, 0.0, 0.0);
            }
        }
        data.jacobian.set_column(j, &col);
    }
}

/// The 3×N positional Jacobian of the tip (rows x, y, z of [`jacobian`]).
pub fn position_jacobian<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
) -> SMatrix<f64, 3, N> {
    jacobian(model, data, q).fixed_rows::<3>(0).into_owned()
}

/// `J̇(q, q̇)·q̇`: the tip's classical acceleration at `q̈ = 0`, base axes,
/// `[linear; angular]`. `ẍ = J q̈ + J̇ q̇` is what the IK needs. Runs forward
/// kinematics and fills `data.v`, `data.a`.
pub fn jdot_qdot<const N: usize>(
    model: &Model<N>,
    data: &mut Data<N>,
    q: &SVector<f64, N>,
    v: &SVector<f64, N>,
) -> Vector6<f64> {
    forward_kinematics(model, data, q);
    for i in 0..N {
        let jk = &model.joints[i];
        let p = model.parents[i];
        let (vp, ap) = if p == BASE {
            (Motion::ZERO, Motion::ZERO)
        } else {
            (data.v[p], data.a[p])
        };
        let li = &data.li_m_i[i];
        let vi = li.act_inv_motion(&vp) + jk.motion(v[i]);
        data.a[i] = li.act_inv_motion(&ap) + jk.cross_motion(&vi, v[i]);
        data.v[i] = vi;
    }
    let t = &model.tip;
    if t.body == BASE {
        return Vector6::zeros();
    }
    let vt = t.placement.act_inv_motion(&data.v[t.body]);
    let at = t.placement.act_inv_motion(&data.a[t.body]);
    let lin = at.lin + vt.ang.cross(&vt.lin);
    let r = &data.o_m_tip.rot;
    let lin = r * lin;
    let ang = r * at.ang;
    Vector6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
}
