//! The drive of each joint: DC motor, gearbox (or lead screw) and quadrature
//! encoder, and the conversions between encoder counts and joint positions
//! that the host loop and the MCU emulator share.
//!
//! Encoders are incremental and mounted on the motor shaft: a joint moves
//! `counts_per_rev · N / 2π` counts per radian (revolute) or per metre
//! (prismatic, where the "gear ratio" `N` of [`DcMotor`] is the motor angle
//! per metre of travel, `2π / lead`). Count 0 is joint position 0, unless the
//! host homes by placement (`hwloop::HostConfig::home_at_rest`: the counts
//! read at start-up are the start posture).
//!
//! [`anat_drives`] lists the *assumed* ANAT drives, chosen so that the encoder
//! resolution equals the simulator's `realistic` preset (40 000 counts per
//! joint revolution, 1 µm on the lift).

use crate::message::{ChannelConfig, DUTY_FULL};
use crate::motor::DcMotor;
use core::f64::consts::TAU;

/// One joint's drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// Motor, gearbox and supply. For a prismatic joint `gear_ratio` is in
    /// motor radians per metre and the "torque" is a force in N.
    pub motor: DcMotor,
    /// Quadrature counts per motor revolution (4 × encoder lines).
    pub counts_per_rev: u32,
    /// Largest |duty| the node may apply (Configure `duty_limit`).
    pub duty_limit: u16,
    /// Over-current trip in mA (Configure `current_limit`), 0 = off.
    pub current_limit_ma: u16,
    /// A holding brake, engaged whenever the bridge is off (Disabled, Fault)
    /// and released while it is driven: a vertical axis must not fall when
    /// the PWM goes off. The emulator holds such a joint still while braked.
    pub brake: bool,
}

impl Drive {
    /// Encoder counts per joint unit (rad or m): `counts_per_rev · N / 2π`.
    pub fn counts_per_unit(&self) -> f64 {
        f64::from(self.counts_per_rev) * self.motor.gear_ratio / TAU
    }

    /// Joint position of an (unwrapped) encoder count.
    pub fn position(&self, counts: i64) -> f64 {
        counts as f64 / self.counts_per_unit()
    }

    /// The encoder count at joint position `q` (the count of the last edge
    /// passed: `floor`). Non-finite positions give 0.
    ///
    /// ```
    /// use anat_hw::drive::anat_drives;
    /// let d = anat_drives()[1];
    /// assert_eq!(d.counts(1.0e-4), 0);
    /// assert_eq!(d.counts(std::f64::consts::TAU), 40_000);
    /// assert_eq!(d.counts(-1.0e-9), -1);
    /// ```
    pub fn counts(&self, q: f64) -> i64 {
        let c = libm::floor(q * self.counts_per_unit());
        if c.is_finite() {
            c as i64
        } else {
            0
        }
    }

    /// The node configuration of this drive's channel.
    pub fn channel_config(&self) -> ChannelConfig {
        ChannelConfig {
            duty_limit: self.duty_limit,
            current_limit_ma: self.current_limit_ma,
            counts_per_rev: self.counts_per_rev,
        }
    }
}

/// Lead of the lift's ball screw (*assumed*), m per motor revolution.
pub const LIFT_LEAD_M: f64 = 0.004;

/// Over-current trip of every ANAT channel (*assumed*), mA: above the 2.5 A a
/// revolute joint needs for its 10 N·m effort limit (2.8 A for the lift's 200 N),
/// below the 12 A stall current.
pub const ANAT_CURRENT_LIMIT_MA: u16 = 8000;

/// The *assumed* drives of ANAT joints 1–5, in model order:
///
/// | joint | motor | reduction | encoder | resolution | peak at the joint |
/// |---|---|---|---|---|---|
/// | 1 (lift) | [`DcMotor::ANAT_ASSUMED`] (24 V, 2 Ω, 0.05 N·m/A) | 4 mm ball screw, η = 0.9 | 1000 lines (4000 counts/rev) | 1 µm | 848 N stall, 0.31 m/s no-load |
/// | 2–5 | [`DcMotor::ANAT_ASSUMED`] | 100:1, η = 0.8 | 100 lines (400 counts/rev) | 40 000 counts/rev | 48 N·m stall, 4.8 rad/s no-load |
///
/// Full duty allowed; over-current trip [`ANAT_CURRENT_LIMIT_MA`]. The lift
/// (a back-drivable ball screw carrying the arm against gravity) has a
/// holding brake; joints 2–5 move in the horizontal plane and have none.
pub fn anat_drives() -> [Drive; 5] {
    let revolute = Drive {
        motor: DcMotor::ANAT_ASSUMED,
        counts_per_rev: 400,
        duty_limit: DUTY_FULL as u16,
        current_limit_ma: ANAT_CURRENT_LIMIT_MA,
        brake: false,
    };
    let lift = Drive {
        motor: DcMotor {
            gear_ratio: TAU / LIFT_LEAD_M,
            efficiency: 0.9,
            ..DcMotor::ANAT_ASSUMED
        },
        counts_per_rev: 4000,
        brake: true,
        ..revolute
    };
    [lift, revolute, revolute, revolute, revolute]
}

/// How joints are spread over nodes: with `nodes` nodes for `joints` joints
/// (`joints / 2 ≤ nodes ≤ joints`, rounded up), the first `joints − nodes`
/// nodes drive two joints and the rest one, in joint order. Node `k` (from 0)
/// has address `k + 1`. Returns the channel count of each node, or `None`
/// when `nodes` cannot cover `joints`.
///
/// ```
/// use anat_hw::drive::channel_layout;
/// assert_eq!(channel_layout(5, 3).as_deref(), Some(&[2u8, 2, 1][..]));
/// assert_eq!(channel_layout(5, 5).as_deref(), Some(&[1u8; 5][..]));
/// assert_eq!(channel_layout(5, 2), None);
/// ```
#[cfg(feature = "std")]
pub fn channel_layout(joints: usize, nodes: usize) -> Option<std::vec::Vec<u8>> {
    if nodes == 0 || nodes > joints || nodes * 2 < joints || nodes > 254 {
        return None;
    }
    let two = joints - nodes;
    Some((0..nodes).map(|k| if k < two { 2 } else { 1 }).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolution_matches_the_realistic_preset() {
        let d = anat_drives();
        assert!((d[0].counts_per_unit() - 1.0e6).abs() < 1e-6);
        for j in &d[1..] {
            assert!((j.counts_per_unit() * TAU - 40_000.0).abs() < 1e-6);
        }
    }

    #[test]
    fn counts_round_trip() {
        for d in anat_drives() {
            for c in [-123_456i64, -1, 0, 1, 99_999] {
                // The middle of the count's interval maps back to it.
                let q = (c as f64 + 0.5) / d.counts_per_unit();
                assert_eq!(d.counts(q), c);
                assert!((d.position(c) - (q - 0.5 / d.counts_per_unit())).abs() < 1e-12);
            }
            assert_eq!(d.counts(f64::NAN), 0);
        }
    }
}
