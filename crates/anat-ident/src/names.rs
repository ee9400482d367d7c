//! Readable names of the regressor's columns.

use anat_core::regressor::{BODY_PARAMS, JOINT_PARAMS};

const INERTIAL: [&str; BODY_PARAMS] = [
    "m", "mc_x", "mc_y", "mc_z", "I_xx", "I_xy", "I_yy", "I_xz", "I_yz", "I_zz",
];
const DRIVE: [&str; JOINT_PARAMS] = ["fv", "fc", "ia"];

/// Name of column `col` of an `n`-joint regressor, bodies and joints counted
/// from 1: `m_3`, `mc_x_3`, `I_zz_2`, `fv_1` (viscous), `fc_1` (Coulomb),
/// `ia_1` (armature).
pub fn param_name(n: usize, col: usize) -> String {
    if col < BODY_PARAMS * n {
        format!("{}_{}", INERTIAL[col % BODY_PARAMS], col / BODY_PARAMS + 1)
    } else {
        let r = col - BODY_PARAMS * n;
        format!("{}_{}", DRIVE[r % JOINT_PARAMS], r / JOINT_PARAMS + 1)
    }
}

/// All column names of an `n`-joint regressor.
pub fn param_names(n: usize) -> Vec<String> {
    (0..anat_core::regressor::param_count(n))
        .map(|c| param_name(n, c))
        .collect()
}
