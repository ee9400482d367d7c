//! Spatial algebra: rigid transforms, motion and force vectors, rigid-body inertia.
//!
//! Conventions (docs/design.md): spatial vectors are `[linear; angular]`; a transform
//! `a_m_b` maps coordinates in frame `b` to frame `a` (Pinocchio's `aMb`).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

/// Skew-symmetric cross-product matrix `[v]×`.
#[inline(always)]
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// A rigid transform `aMb`: `x_a = rot · x_b + trans`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    /// Rotation matrix (columns are the axes of `b` expressed in `a`).
    pub rot: Matrix3<f64>,
    /// Origin of `b` expressed in `a` \[m\].
    pub trans: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl Se3 {
    /// The identity transform.
    pub const IDENTITY: Se3 = Se3 {
        rot: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        trans: Vector3::new(0.0, 0.0, 0.0),
    };

    /// From a rotation and a translation.
    #[inline]
    pub fn new(rot: Matrix3<f64>, trans: Vector3<f64>) -> Self {
        Self { rot, trans }
    }

    /// From URDF `xyz` and `rpy` (fixed-axis roll-pitch-yaw: `R = Rz(y) Ry(p) Rx(r)`).
    pub fn from_xyz_rpy(xyz: [f64; 3], rpy: [f64; 3]) -> Self {
        let (sr, cr) = libm::sincos(rpy[0]);
        let (sp, cp) = libm::sincos(rpy[1]);
        let (sy, cy) = libm::sincos(rpy[2]);
        let rot = Matrix3::new(
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        );
        Self::new(rot, Vector3::new(xyz[0], xyz[1], xyz[2]))
    }

    /// Composition `self * other` (`aMb * bMc = aMc`).
    #[inline(always)]
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            rot: self.rot * other.rot,
            trans: self.rot * other.trans + self.trans,
        }
    }

    /// Inverse transform (`bMa`).
    #[inline]
    pub fn inverse(&self) -> Se3 {
        let rt = self.rot.transpose();
        Se3 {
            rot: rt,
            trans: -(rt * self.trans),
        }
    }

    /// Transform a point from `b` to `a`.
    #[inline(always)]
    pub fn transform_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rot * p + self.trans
    }

    /// Motion expressed in `b` → expressed in `a`.
    #[inline(always)]
    pub fn act_motion(&self, m: &Motion) -> Motion {
        let ang = self.rot * m.ang;
        let lin = self.rot * m.lin + self.trans.cross(&ang);
        Motion { lin, ang }
    }

    /// Motion expressed in `a` → expressed in `b`.
    #[inline(always)]
    pub fn act_inv_motion(&self, m: &Motion) -> Motion {
        let rt = self.rot.transpose();
        Motion {
            lin: rt * (m.lin - self.trans.cross(&m.ang)),
            ang: rt * m.ang,
        }
    }

    /// Force expressed in `b` → expressed in `a`.
    #[inline(always)]
    pub fn act_force(&self, f: &Force) -> Force {
        let lin = self.rot * f.lin;
        let ang = self.rot * f.ang + self.trans.cross(&lin);
        Force { lin, ang }
    }

    /// Force expressed in `a` → expressed in `b`.
    #[inline(always)]
    pub fn act_inv_force(&self, f: &Force) -> Force {
        let rt = self.rot.transpose();
        Force {
            lin: rt * f.lin,
            ang: rt * (f.ang - self.trans.cross(&f.lin)),
        }
    }

    /// Inertia expressed in `b` → expressed in `a`.
    #[inline]
    pub fn act_inertia(&self, y: &Inertia) -> Inertia {
        Inertia {
            mass: y.mass,
            com: self.transform_point(&y.com),
            rot_inertia: self.rot * y.rot_inertia * self.rot.transpose(),
        }
    }

    /// The 4×4 homogeneous matrix.
    pub fn to_homogeneous(&self) -> nalgebra::Matrix4<f64> {
        let mut h = nalgebra::Matrix4::identity();
        h.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        h.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.trans);
        h
    }

    /// The 6×6 motion transform matrix (`[linear; angular]` ordering).
    pub fn motion_matrix(&self) -> Matrix6<f64> {
        let mut x = Matrix6::zeros();
        x.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(3, 3).copy_from(&self.rot);
        x.fixed_view_mut::<3, 3>(0, 3)
            .copy_from(&(skew(&self.trans) * self.rot));
        x
    }
}

/// A rotation that only permutes the axes and flips signs (URDF `rpy` of
/// multiples of π/2, or none): column `k` is `sign[k] · e_{index[k]}`. Right
/// multiplication by it picks columns instead of multiplying.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct AxisPerm {
    index: [usize; 3],
    sign: [f64; 3],
}

impl AxisPerm {
    /// `rot` as a signed permutation, if every entry is within rounding
    /// (1e-15) of 0 or ±1 — `from_xyz_rpy` of an exact `±π/2` leaves `cos` at
    /// 6e-17; a coarser literal (`1.5708`) is not one.
    pub(crate) fn of(rot: &Matrix3<f64>) -> Option<Self> {
        const TOL: f64 = 1e-15;
        let mut index = [0; 3];
        let mut sign = [0.0; 3];
        for k in 0..3 {
            let mut found = None;
            for r in 0..3 {
                let x = rot[(r, k)];
                if (x.abs() - 1.0).abs() <= TOL {
                    if found.is_some() {
                        return None;
                    }
                    found = Some((r, x.signum()));
                } else if x.abs() > TOL {
                    return None;
                }
            }
            let (r, s) = found?;
            index[k] = r;
            sign[k] = s;
        }
        // A permutation, not two columns on the same axis.
        if index[0] == index[1] || index[0] == index[2] || index[1] == index[2] {
            return None;
        }
        Some(Self { index, sign })
    }

    /// `r · self`.
    #[inline(always)]
    pub(crate) fn right_mul(&self, r: &Matrix3<f64>) -> Matrix3<f64> {
        let col = |k: usize| r.column(self.index[k]) * self.sign[k];
        Matrix3::from_columns(&[col(0), col(1), col(2)])
    }
}

/// A spatial motion vector (twist or spatial acceleration), `[linear; angular]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// Linear part \[m/s\] (velocity of the point at the frame origin).
    pub lin: Vector3<f64>,
    /// Angular part \[rad/s\].
    pub ang: Vector3<f64>,
}

impl Motion {
    /// The zero motion.
    pub const ZERO: Motion = Motion {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    /// From linear and angular parts.
    #[inline(always)]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Spatial cross product `self × other` (motion × motion).
    #[inline(always)]
    pub fn cross(&self, other: &Motion) -> Motion {
        Motion {
            lin: self.ang.cross(&other.lin) + self.lin.cross(&other.ang),
            ang: self.ang.cross(&other.ang),
        }
    }

    /// Dual cross product `self ×* f` (motion × force).
    #[inline(always)]
    pub fn cross_force(&self, f: &Force) -> Force {
        Force {
            lin: self.ang.cross(&f.lin),
            ang: self.ang.cross(&f.ang) + self.lin.cross(&f.lin),
        }
    }

    /// As a 6-vector `[linear; angular]`.
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }
}

/// A spatial force vector (wrench), `[force; torque]`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Force {
    /// Force \[N\].
    pub lin: Vector3<f64>,
    /// Torque about the frame origin \[N·m\].
    pub ang: Vector3<f64>,
}

impl Force {
    /// The zero force.
    pub const ZERO: Force = Force {
        lin: Vector3::new(0.0, 0.0, 0.0),
        ang: Vector3::new(0.0, 0.0, 0.0),
    };

    /// From force and torque.
    #[inline(always)]
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// Power pairing `⟨self, m⟩`.
    #[inline(always)]
    pub fn dot(&self, m: &Motion) -> f64 {
        self.lin.dot(&m.lin) + self.ang.dot(&m.ang)
    }

    /// As a 6-vector `[force; torque]`.
    pub fn to_vector(&self) -> Vector6<f64> {
        Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }
}

/// `+`, `-`, `+=` and `* f64` on a pair of 3-vectors `{lin, ang}`.
macro_rules! spatial_vector_ops {
    ($t:ident) => {
        impl core::ops::Add for $t {
            type Output = $t;
            #[inline(always)]
            fn add(self, o: $t) -> $t {
                $t {
                    lin: self.lin + o.lin,
                    ang: self.ang + o.ang,
                }
            }
        }
        impl core::ops::Sub for $t {
            type Output = $t;
            #[inline(always)]
            fn sub(self, o: $t) -> $t {
                $t {
                    lin: self.lin - o.lin,
                    ang: self.ang - o.ang,
                }
            }
        }
        impl core::ops::AddAssign for $t {
            #[inline(always)]
            fn add_assign(&mut self, o: $t) {
                self.lin += o.lin;
                self.ang += o.ang;
            }
        }
        impl core::ops::Mul<f64> for $t {
            type Output = $t;
            #[inline(always)]
            fn mul(self, s: f64) -> $t {
                $t {
                    lin: self.lin * s,
                    ang: self.ang * s,
                }
            }
        }
    };
}
spatial_vector_ops!(Motion);
spatial_vector_ops!(Force);

/// Rigid-body inertia: mass, centre of mass and rotational inertia about the COM,
/// all expressed in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertia {
    /// Mass \[kg\].
    pub mass: f64,
    /// Centre of mass in the body frame \[m\].
    pub com: Vector3<f64>,
    /// Rotational inertia about the COM, body axes \[kg·m²\].
    pub rot_inertia: Matrix3<f64>,
}

impl Default for Inertia {
    fn default() -> Self {
        Self::ZERO
    }
}

impl Inertia {
    /// A massless body.
    pub const ZERO: Inertia = Inertia {
        mass: 0.0,
        com: Vector3::new(0.0, 0.0, 0.0),
        rot_inertia: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From mass, COM and inertia about the COM.
    pub fn new(mass: f64, com: Vector3<f64>, rot_inertia: Matrix3<f64>) -> Self {
        Self {
            mass,
            com,
            rot_inertia,
        }
    }

    /// Momentum `I · v` of the body moving with twist `v`.
    #[inline(always)]
    pub fn mul_motion(&self, v: &Motion) -> Force {
        let lin = (v.lin - self.com.cross(&v.ang)) * self.mass;
        let ang = self.rot_inertia * v.ang + self.com.cross(&lin);
        Force { lin, ang }
    }

    /// Sum of two inertias expressed in the same frame (parallel-axis theorem).
    pub fn add(&self, o: &Inertia) -> Inertia {
        let m = self.mass + o.mass;
        if m <= 0.0 {
            return Inertia {
                mass: 0.0,
                com: Vector3::zeros(),
                rot_inertia: self.rot_inertia + o.rot_inertia,
            };
        }
        let com = (self.com * self.mass + o.com * o.mass) / m;
        let shift = |mass: f64, c: &Vector3<f64>| -> Matrix3<f64> {
            let d = c - com;
            (Matrix3::identity() * d.norm_squared() - d * d.transpose()) * mass
        };
        Inertia {
            mass: m,
            com,
            rot_inertia: self.rot_inertia
                + o.rot_inertia
                + shift(self.mass, &self.com)
                + shift(o.mass, &o.com),
        }
    }

    /// The 6×6 spatial inertia matrix (`[linear; angular]` ordering).
    pub fn matrix(&self) -> Matrix6<f64> {
        let mut y = Matrix6::zeros();
        let c = skew(&self.com);
        let m = self.mass;
        y.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&(Matrix3::identity() * m));
        y.fixed_view_mut::<3, 3>(0, 3).copy_from(&(-c * m));
        y.fixed_view_mut::<3, 3>(3, 0).copy_from(&(c * m));
        y.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(self.rot_inertia - c * c * m));
        y
    }
}

#[cfg(test)]
mod axis_perm_tests {
    use super::*;
    use core::f64::consts::FRAC_PI_2;

    #[test]
    fn signed_permutations_are_recognised_and_pick_columns() {
        let r = Se3::from_xyz_rpy([0.0; 3], [0.3, -0.7, 1.1]).rot;
        for rpy in [
            [FRAC_PI_2, 0.0, 0.0],
            [-FRAC_PI_2, 0.0, 0.0],
            [0.0, FRAC_PI_2, 0.0],
            [0.0, 0.0, 2.0 * FRAC_PI_2],
            [0.0, 0.0, 0.0],
        ] {
            let p = Se3::from_xyz_rpy([0.0; 3], rpy).rot;
            let pm = AxisPerm::of(&p).expect("a signed permutation");
            // Against the plain product (p itself carries 6e-17 instead of 0).
            assert!((pm.right_mul(&r) - r * p).amax() < 1e-15, "{rpy:?}");
        }
        // A coarse π/2 literal and a general rotation are not permutations.
        let coarse = Se3::from_xyz_rpy([0.0; 3], [0.0, FRAC_PI_2 - 4.9e-12, 0.0]).rot; // the UR5 URDF's 1.57079632679
        assert!(AxisPerm::of(&coarse).is_none());
        assert!(AxisPerm::of(&r).is_none());
        // Two columns on one axis (not a rotation) is refused too.
        let bad = Matrix3::new(1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        assert!(AxisPerm::of(&bad).is_none());
    }
}
