//! Composite rigid-body algorithm: the joint-space mass matrix `B(q)`.

use crate::data::Data;
use crate::model::{Model, BASE};
use nalgebra::{SMatrix, SVector};

/// Mass matrix `B(q)` including the armature (symmetric, both triangles), written to and returned from
/// `data.mass_matrix`.
pub fn crba<'a, const N: usize>(
    model: &Model<N>,
    data: &'a mut Data<N>,
    q: &SVector<f64, N>,
) -> &'a SMatrix<f64, N, N> {
    for i in 0..N {
        data.li_m_i[i] = model.joints[i].placement_at(&model.placements[i], q[i]);
        data.y_crb[i] = model.inertias[i];
    }
    data.mass_matrix.fill(0.0);
    for i in (0..N).rev() {
        let jk = &model.joints[i];
        let mut f = data.y_crb[i].mul_motion(&jk.motion(1.0));
        data.mass_matrix[(i, i)] = jk.project(&f) + model.armature[i];
        let mut j = i;
        while model.parents[j] != BASE {
            f = data.li_m_i[j].act_force(&f);
            j = model.parents[j];
            let mji = model.joints[j].project(&f);
            data.mass_matrix[(j, i)] = mji;
            data.mass_matrix[(i, j)] = mji;
        }
        let p = model.parents[i];
        if p != BASE {
            let yi = data.li_m_i[i].act_inertia(&data.y_crb[i]);
            data.y_crb[p] = data.y_crb[p].add(&yi);
        }
    }
    &data.mass_matrix
}
