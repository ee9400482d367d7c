//! The physical plant behind the motor nodes: the H-bridges' duties drive
//! the [`DcMotor`](crate::motor::DcMotor) of each joint's [`Drive`], whose
//! torques drive the rigid-body simulator of `anat-core`.
//!
//! One period ([`Plant::step`]): each joint's torque (force, for a prismatic
//! joint) is the motor model's at the bridge's duty and the joint's speed at
//! the start of the period (quasi-static: the winding's `L/R` is neglected),
//! 0 with the bridge off; the simulator integrates the period with that
//! torque held (its `plant_dt` RK4 sub-steps, friction, saturation and noise
//! per its [`SimConfig`]); a joint with a holding brake ([`Drive::brake`])
//! whose bridge is off stays where it was, at rest.
//!
//! This is the one implementation of the plant: the MCU emulator
//! ([`crate::emulator`]) steps it once per control period, and the simavr
//! harness of the C firmware steps it through the C ABI of the
//! `anat-plant-ffi` crate (`firmware/sim/anat_plant.h`) every 100 µs.

use crate::drive::Drive;
use crate::motor::OperatingPoint;
use anat_core::{Model, SimConfig, Simulator};
use nalgebra::SVector;

/// The drives, motors and rigid body of the robot (module docs).
#[derive(Debug, Clone)]
pub struct Plant<const N: usize> {
    sim: Simulator<N>,
    drives: [Drive; N],
    duty: [f64; N],
    on: [bool; N],
}

/// A simulator configuration for a plant stepped every `period` seconds
/// instead of `sim.control_dt`: the same integrator step (`plant_dt`, or
/// `period` when that is shorter), and the torque noise scaled by
/// `√(control_dt / period)` so that the disturbance has the same power
/// (impulse variance per second) as at the original period. Everything else
/// is unchanged.
///
/// ```
/// use anat_core::SimConfig;
/// let c = anat_hw::plant::with_period(SimConfig::realistic(), 1e-4);
/// assert_eq!((c.control_dt, c.plant_dt), (1e-4, 1e-4));
/// assert!((c.torque_noise - 0.005 * 10f64.sqrt()).abs() < 1e-15);
/// ```
pub fn with_period(sim: SimConfig, period: f64) -> SimConfig {
    let scale = if period > 0.0 && sim.control_dt > 0.0 {
        libm::sqrt(sim.control_dt / period)
    } else {
        1.0
    };
    SimConfig {
        control_dt: period,
        plant_dt: if period < sim.plant_dt {
            period
        } else {
            sim.plant_dt
        },
        torque_noise: sim.torque_noise * scale,
        ..sim
    }
}

impl<const N: usize> Plant<N> {
    /// A plant of `model` (with `sim`'s mismatch, friction, saturation and
    /// noise; `sim.control_dt` is the period of [`Plant::step`]) at rest at
    /// `q0`, driven through `drives`; every bridge off.
    pub fn new(
        model: &Model<N>,
        sim: SimConfig,
        q0: SVector<f64, N>,
        drives: [Drive; N],
    ) -> Result<Plant<N>, anat_core::Error> {
        Ok(Plant {
            sim: Simulator::new(model, sim, q0)?,
            drives,
            duty: [0.0; N],
            on: [false; N],
        })
    }

    /// Sets joint `joint`'s bridge: `fraction` of full PWM (`-1.0..=1.0`,
    /// clamped; sign = direction) and whether the bridge is driven. Returns
    /// `false` (and changes nothing) for a joint index out of range.
    pub fn set_bridge(&mut self, joint: usize, fraction: f64, on: bool) -> bool {
        match (self.duty.get_mut(joint), self.on.get_mut(joint)) {
            (Some(d), Some(o)) => {
                *d = if fraction.is_nan() {
                    0.0
                } else {
                    fraction.clamp(-1.0, 1.0)
                };
                *o = on;
                true
            }
            _ => false,
        }
    }

    /// Joint `joint`'s bridge: duty fraction and driven (`(0.0, false)` out of range).
    pub fn bridge(&self, joint: usize) -> (f64, bool) {
        match (self.duty.get(joint), self.on.get(joint)) {
            (Some(d), Some(o)) => (*d, *o),
            _ => (0.0, false),
        }
    }

    /// Voltage, current and torque of joint `joint`'s motor now (bridge
    /// duty, present joint speed); all zero with the bridge off or out of range.
    pub fn operating_point(&self, joint: usize) -> OperatingPoint {
        let off = OperatingPoint {
            voltage_v: 0.0,
            current_a: 0.0,
            torque_nm: 0.0,
        };
        let (duty, on) = self.bridge(joint);
        match (self.drives.get(joint), self.sim.v().get(joint)) {
            (Some(d), Some(&qd)) if on => d.motor.forward_fraction(duty, qd),
            _ => off,
        }
    }

    /// Motor current of joint `joint` now, A (0 with the bridge off).
    pub fn current_a(&self, joint: usize) -> f64 {
        self.operating_point(joint).current_a
    }

    /// `true` when joint `joint` is held by its brake (it has one and its
    /// bridge is off).
    pub fn braked(&self, joint: usize) -> bool {
        self.drives.get(joint).is_some_and(|d| d.brake) && !self.bridge(joint).1
    }

    /// Integrates one period with the bridges as set (module docs). On an
    /// error (the plant diverged) the state is unchanged.
    pub fn step(&mut self) -> Result<(), anat_core::Error> {
        let tau = SVector::<f64, N>::from_fn(|j, _| self.operating_point(j).torque_nm);
        let q0 = *self.sim.q();
        self.sim.step(&tau)?;
        if (0..N).any(|j| self.braked(j)) {
            let (mut q, mut v) = (*self.sim.q(), *self.sim.v());
            for j in (0..N).filter(|&j| self.braked(j)) {
                q[j] = q0[j];
                v[j] = 0.0;
            }
            self.sim.set_state(q, v);
        }
        Ok(())
    }

    /// True joint positions, m or rad.
    pub fn q(&self) -> &SVector<f64, N> {
        self.sim.q()
    }

    /// True joint velocities.
    pub fn v(&self) -> &SVector<f64, N> {
        self.sim.v()
    }

    /// Plant time, s.
    pub fn time(&self) -> f64 {
        self.sim.time()
    }

    /// The period of [`Plant::step`], s.
    pub fn period(&self) -> f64 {
        self.sim.config().control_dt
    }

    /// The drives.
    pub fn drives(&self) -> &[Drive; N] {
        &self.drives
    }

    /// The rigid-body simulator.
    pub fn simulator(&self) -> &Simulator<N> {
        &self.sim
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::drive::anat_drives;
    use anat_core::experiment::anat_rest;

    fn plant(sim: SimConfig) -> Plant<5> {
        Plant::new(&Model::anat(), sim, anat_rest(), anat_drives()).unwrap()
    }

    #[test]
    fn braked_lift_holds_and_released_lift_falls() {
        let mut p = plant(SimConfig::ideal());
        let z0 = p.q()[0];
        for _ in 0..100 {
            p.step().unwrap();
        }
        assert_eq!(p.q()[0], z0, "brake holds the lift with its bridge off");
        // Bridge on at zero duty: the motor only brakes by its back-EMF; gravity wins.
        p.set_bridge(0, 0.0, true);
        for _ in 0..100 {
            p.step().unwrap();
        }
        assert!(p.q()[0] < z0 - 1e-4, "falls: {} vs {z0}", p.q()[0]);
        assert!(p.v()[0] < 0.0);
        assert!(
            p.current_a(0) > 0.0,
            "back-EMF of a falling lift drives current"
        );
    }

    #[test]
    fn torque_is_the_motor_models() {
        let mut p = plant(SimConfig::ideal());
        assert!(p.set_bridge(1, 0.25, true));
        assert!(!p.set_bridge(5, 0.25, true));
        let d = anat_drives()[1];
        assert_eq!(p.operating_point(1), d.motor.forward_fraction(0.25, 0.0));
        p.step().unwrap();
        assert!(p.v()[1] > 0.0, "positive duty drives the joint positive");
        let qd = p.v()[1];
        assert_eq!(p.operating_point(1), d.motor.forward_fraction(0.25, qd));
        p.set_bridge(1, 0.25, false);
        assert_eq!(p.current_a(1), 0.0);
        assert_eq!(p.bridge(9), (0.0, false));
    }

    #[test]
    fn shorter_period_same_trajectory() {
        // Ten 0.1 ms periods of a constant duty against one 1 ms period: the
        // same RK4 step; only the back-EMF's zero-order hold differs.
        let base = SimConfig::ideal();
        let mut a = plant(base);
        let mut b = plant(with_period(base, 1e-4));
        for j in 1..5 {
            a.set_bridge(j, 0.1, true);
            b.set_bridge(j, 0.1, true);
        }
        for _ in 0..200 {
            a.step().unwrap();
            for _ in 0..10 {
                b.step().unwrap();
            }
        }
        assert!((a.time() - b.time()).abs() < 1e-9);
        for j in 1..5 {
            let (qa, qb) = (a.q()[j], b.q()[j]);
            assert!((qa - anat_rest()[j]).abs() > 0.02, "{j} moved: {qa}");
            assert!(
                (qa - qb).abs() < 0.02 * (qa - anat_rest()[j]).abs(),
                "{j}: {qa} {qb}"
            );
        }
    }
}
