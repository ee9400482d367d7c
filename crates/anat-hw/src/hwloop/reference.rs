//! What the loop tracks: one desired joint-space sample per cycle, from a
//! workspace path through the closed-loop IK ([`Workspace`], `anat run`) or
//! from a joint-space path directly ([`JointSpace`], the excitation of
//! `anat identify --port`).

use anat_core::kinematics::forward_kinematics;
use anat_core::trajectory::Trajectory;
use anat_core::{Data, Ik, JointSample, Model};
use nalgebra::Vector3;

/// One cycle's reference.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Desired<const N: usize> {
    /// Desired joint position, velocity and acceleration.
    pub joint: JointSample<N>,
    /// Desired tool position, base frame \[m\] (a joint path: the forward
    /// kinematics of its `q`).
    pub x: Vector3<f64>,
    /// The IK's task-space error at this sample \[m\] (0 for a joint path).
    pub ik_error: f64,
}

/// A reference the loop samples once per cycle, in order of time.
pub trait Reference<const N: usize> {
    /// The desired sample at trajectory time `t` \[s\]; the next call will be
    /// for `t + dt`. The loop also calls it for the cycles a missed deadline
    /// skips (output unused), so a stateful reference stays continuous.
    fn step(&mut self, model: &Model<N>, t: f64, dt: f64) -> anat_core::Result<Desired<N>>;
}

/// A workspace path of the tool point, turned into joint samples by the
/// closed-loop IK (its state advances by `dt` per step).
pub struct Workspace<'a, Tr: Trajectory + ?Sized, const N: usize> {
    /// The IK, started at the start posture.
    pub ik: &'a mut Ik<N>,
    /// The path.
    pub traj: &'a Tr,
}

impl<Tr: Trajectory + ?Sized, const N: usize> Reference<N> for Workspace<'_, Tr, N> {
    fn step(&mut self, model: &Model<N>, t: f64, dt: f64) -> anat_core::Result<Desired<N>> {
        let xs = self.traj.sample(t);
        let joint = self.ik.step(model, &xs, dt)?;
        Ok(Desired {
            joint,
            x: xs.x,
            ik_error: self.ik.status().position_error,
        })
    }
}

/// A joint-space path: position, velocity and acceleration as functions of
/// time (analytic, so that the acceleration is the velocity's derivative).
pub trait JointTrajectory<const N: usize> {
    /// Total duration \[s\]; `sample` holds the final point after it.
    fn duration(&self) -> f64;
    /// The sample at time `t` \[s\].
    fn sample(&self, t: f64) -> JointSample<N>;
}

/// A [`JointTrajectory`] tracked as it is (no IK); the desired tool position
/// reported is the forward kinematics of its `q`.
pub struct JointSpace<'a, J: JointTrajectory<N> + ?Sized, const N: usize> {
    traj: &'a J,
    data: Data<N>,
}

impl<'a, J: JointTrajectory<N> + ?Sized, const N: usize> JointSpace<'a, J, N> {
    /// The reference of `traj` on `model`.
    pub fn new(model: &Model<N>, traj: &'a J) -> Self {
        Self {
            traj,
            data: Data::new(model),
        }
    }
}

impl<J: JointTrajectory<N> + ?Sized, const N: usize> Reference<N> for JointSpace<'_, J, N> {
    fn step(&mut self, model: &Model<N>, t: f64, _dt: f64) -> anat_core::Result<Desired<N>> {
        let joint = self.traj.sample(t);
        forward_kinematics(model, &mut self.data, &joint.q);
        Ok(Desired {
            joint,
            x: self.data.o_m_tip.trans,
            ik_error: 0.0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::SVector;

    struct Ramp;
    impl JointTrajectory<5> for Ramp {
        fn duration(&self) -> f64 {
            1.0
        }
        fn sample(&self, t: f64) -> JointSample<5> {
            let mut q = SVector::from(anat_core::plan::ANAT_REST);
            q[0] = 0.01 * t;
            JointSample {
                q,
                v: SVector::zeros(),
                a: SVector::zeros(),
            }
        }
    }

    #[test]
    fn a_joint_path_is_passed_through_with_its_tool_position() {
        let m = Model::<5>::anat();
        let mut r = JointSpace::new(&m, &Ramp);
        let d = r.step(&m, 0.5, 1e-3).unwrap();
        assert_eq!(d.joint.q[0], 0.005);
        assert_eq!(d.ik_error, 0.0);
        // Joint 1 is the vertical lift: the tool rises by exactly q1 from the
        // rest posture's tool position.
        let d0 = r.step(&m, 0.0, 1e-3).unwrap();
        assert!(((d.x - d0.x) - Vector3::new(0.0, 0.0, 0.005)).norm() < 1e-12);
    }
}
