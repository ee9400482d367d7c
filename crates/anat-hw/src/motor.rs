//! A DC motor + gearbox + H-bridge model: duty → voltage → current → torque,
//! and the inverse the host uses to turn a joint-torque command into a duty
//! (or a current set-point).
//!
//! Quasi-static model of a permanent-magnet DC motor driven by a PWM
//! H-bridge from a supply `V_s`:
//!
//! ```text
//! V   = (duty / 32767) · V_s                       (average bridge voltage)
//! ω_m = N · q̇                                      (motor speed, rad/s)
//! i   = (V − k_e · ω_m) / R                        (armature current, A)
//! τ   = η · N · k_t · i                            (joint torque, N·m)
//! ```
//!
//! with `k_e = k_t` in SI units. The armature inductance is neglected: its
//! time constant `L/R` (≈ 0.1 ms for motors of this size) is well below the
//! 1 ms control period. Friction is left to the robot model (anat-core).
//!
//! The ANAT paper gives no motor data; [`DcMotor::ANAT_ASSUMED`] documents
//! the values we assume until the real motors are measured.

use crate::message::DUTY_FULL;

/// Converts a signed fraction of full PWM (`-1.0..=1.0`) to the wire duty.
/// Out-of-range values saturate; NaN gives 0.
///
/// ```
/// use anat_hw::motor::duty_from_fraction;
/// assert_eq!(duty_from_fraction(0.5), 16384);
/// assert_eq!(duty_from_fraction(-2.0), -32767);
/// assert_eq!(duty_from_fraction(f64::NAN), 0);
/// ```
pub fn duty_from_fraction(x: f64) -> i16 {
    if x.is_nan() {
        return 0;
    }
    round_i16(x.clamp(-1.0, 1.0) * f64::from(DUTY_FULL))
}

/// Rounds half away from zero; `x` must be within ±32767 (callers clamp).
/// (`f64::round` is not in `core`.)
fn round_i16(x: f64) -> i16 {
    let r = if x >= 0.0 { x + 0.5 } else { x - 0.5 };
    // `as` truncates toward zero and saturates, so this never wraps.
    r as i16
}

/// The signed fraction of full PWM a wire duty stands for.
///
/// ```
/// assert_eq!(anat_hw::motor::fraction_from_duty(-32767), -1.0);
/// ```
pub fn fraction_from_duty(duty: i16) -> f64 {
    f64::from(duty.max(-DUTY_FULL)) / f64::from(DUTY_FULL)
}

/// Motor, gearbox and supply parameters (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DcMotor {
    /// H-bridge supply voltage `V_s`, V.
    pub supply_v: f64,
    /// Armature (terminal) resistance `R`, Ω, including the bridge's on-resistance.
    pub resistance_ohm: f64,
    /// Torque constant `k_t`, N·m/A (equal to the back-EMF constant, V·s/rad).
    pub torque_constant: f64,
    /// Gear ratio `N` (motor turns per joint turn).
    pub gear_ratio: f64,
    /// Gearbox efficiency `η`, `0 < η ≤ 1`.
    pub efficiency: f64,
}

/// One operating point of the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OperatingPoint {
    /// Average bridge voltage, V.
    pub voltage_v: f64,
    /// Armature current, A.
    pub current_a: f64,
    /// Joint torque, N·m.
    pub torque_nm: f64,
}

impl DcMotor {
    /// Assumed values for the ANAT joints, until measured: a 24 V supply and a
    /// typical 20 W-class brushed motor (R = 2.0 Ω, k_t = 0.05 N·m/A, i.e.
    /// 12 A stall current, 0.6 N·m stall torque at the motor), 100:1
    /// gearbox with 80 % efficiency: ≈ 48 N·m joint stall torque, ≈ 4.8 rad/s
    /// no-load joint speed.
    pub const ANAT_ASSUMED: DcMotor = DcMotor {
        supply_v: 24.0,
        resistance_ohm: 2.0,
        torque_constant: 0.05,
        gear_ratio: 100.0,
        efficiency: 0.8,
    };

    /// Torque per ampere at the joint, `η · N · k_t`, N·m/A.
    pub fn joint_torque_per_amp(&self) -> f64 {
        self.efficiency * self.gear_ratio * self.torque_constant
    }

    /// Joint torque at full duty and standstill, N·m.
    pub fn stall_torque(&self) -> f64 {
        self.joint_torque_per_amp() * self.supply_v / self.resistance_ohm
    }

    /// Joint speed at full duty and no load, rad/s.
    pub fn no_load_speed(&self) -> f64 {
        self.supply_v / (self.torque_constant * self.gear_ratio)
    }

    /// Voltage, current and torque for wire duty `duty` at joint speed `qd` (rad/s).
    ///
    /// ```
    /// use anat_hw::motor::DcMotor;
    /// let m = DcMotor::ANAT_ASSUMED;
    /// let p = m.forward(32767, 0.0);
    /// assert!((p.voltage_v - 24.0).abs() < 1e-12);
    /// assert!((p.current_a - 12.0).abs() < 1e-12);
    /// assert!((p.torque_nm - m.stall_torque()).abs() < 1e-9);
    /// ```
    pub fn forward(&self, duty: i16, qd: f64) -> OperatingPoint {
        self.forward_fraction(fraction_from_duty(duty), qd)
    }

    /// [`DcMotor::forward`] for a duty given as a signed fraction of full
    /// PWM (clamped to `-1.0..=1.0`; NaN gives 0): what a bridge whose PWM
    /// has another resolution than the wire's (the firmware's 400 steps)
    /// applies.
    ///
    /// ```
    /// use anat_hw::motor::DcMotor;
    /// let m = DcMotor::ANAT_ASSUMED;
    /// assert_eq!(m.forward_fraction(-1.0, 0.3), m.forward(-32767, 0.3));
    /// assert_eq!(m.forward_fraction(f64::NAN, 0.0).voltage_v, 0.0);
    /// ```
    pub fn forward_fraction(&self, fraction: f64, qd: f64) -> OperatingPoint {
        let fraction = if fraction.is_nan() {
            0.0
        } else {
            fraction.clamp(-1.0, 1.0)
        };
        let voltage_v = fraction * self.supply_v;
        let back_emf = self.torque_constant * self.gear_ratio * qd;
        let current_a = (voltage_v - back_emf) / self.resistance_ohm;
        OperatingPoint {
            voltage_v,
            current_a,
            torque_nm: self.joint_torque_per_amp() * current_a,
        }
    }

    /// Motor current giving joint torque `torque_nm`, A.
    pub fn current_for_torque(&self, torque_nm: f64) -> f64 {
        torque_nm / self.joint_torque_per_amp()
    }

    /// The SetCurrent set-point (mA, saturated to ±32767; NaN gives 0) for
    /// joint torque `torque_nm`.
    ///
    /// ```
    /// use anat_hw::motor::DcMotor;
    /// // 4 N·m / (0.8 · 100 · 0.05 N·m/A) = 1 A
    /// assert_eq!(DcMotor::ANAT_ASSUMED.current_setpoint_ma(4.0), 1000);
    /// ```
    pub fn current_setpoint_ma(&self, torque_nm: f64) -> i16 {
        let ma = self.current_for_torque(torque_nm) * 1000.0;
        if ma.is_nan() {
            return 0;
        }
        round_i16(ma.clamp(-f64::from(DUTY_FULL), f64::from(DUTY_FULL)))
    }

    /// Bridge voltage needed for joint torque `torque_nm` at joint speed `qd`, V
    /// (not limited to the supply).
    pub fn voltage_for_torque(&self, torque_nm: f64, qd: f64) -> f64 {
        self.current_for_torque(torque_nm) * self.resistance_ohm
            + self.torque_constant * self.gear_ratio * qd
    }

    /// The duty (saturated to ±full; NaN gives 0) that produces joint torque
    /// `torque_nm` at joint speed `qd`: the inverse of [`DcMotor::forward`]
    /// up to quantisation (1/32767 of full) and saturation.
    ///
    /// ```
    /// use anat_hw::motor::DcMotor;
    /// let m = DcMotor::ANAT_ASSUMED;
    /// let d = m.duty_for_torque(10.0, 1.0);
    /// assert!((m.forward(d, 1.0).torque_nm - 10.0).abs() < 0.01);
    /// ```
    pub fn duty_for_torque(&self, torque_nm: f64, qd: f64) -> i16 {
        duty_from_fraction(self.voltage_for_torque(torque_nm, qd) / self.supply_v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const M: DcMotor = DcMotor::ANAT_ASSUMED;

    #[test]
    fn assumed_values_derived_quantities() {
        assert!((M.stall_torque() - 48.0).abs() < 1e-9);
        assert!((M.no_load_speed() - 4.8).abs() < 1e-9);
        // No current at no-load speed and full duty.
        assert!(M.forward(32767, M.no_load_speed()).current_a.abs() < 1e-12);
    }

    #[test]
    fn inverse_within_quantisation() {
        // One duty step changes the torque by stall_torque / 32767.
        let step = M.stall_torque() / 32767.0;
        for i in -40..=40 {
            let tau = f64::from(i) * 1.0;
            for qd in [-3.0, -0.5, 0.0, 0.7, 2.5] {
                let d = M.duty_for_torque(tau, qd);
                let need = M.voltage_for_torque(tau, qd);
                if need.abs() <= M.supply_v {
                    let got = M.forward(d, qd).torque_nm;
                    assert!((got - tau).abs() <= step / 2.0 + 1e-9, "{tau} {qd} {got}");
                } else {
                    assert_eq!(d.unsigned_abs(), 32767, "saturates: {tau} {qd}");
                    assert_eq!(d.signum() as f64, need.signum());
                }
            }
        }
    }

    #[test]
    fn back_emf_opposes_motion() {
        let still = M.forward(10000, 0.0).torque_nm;
        let moving = M.forward(10000, 1.0).torque_nm;
        assert!(moving < still);
    }

    #[test]
    fn duty_conversions_saturate() {
        assert_eq!(duty_from_fraction(1.0), 32767);
        assert_eq!(duty_from_fraction(f64::INFINITY), 32767);
        assert_eq!(duty_from_fraction(f64::NEG_INFINITY), -32767);
        assert_eq!(duty_from_fraction(0.0), 0);
        assert_eq!(fraction_from_duty(i16::MIN), -1.0);
        for d in [-32767i16, -1, 0, 1, 12345, 32767] {
            assert_eq!(duty_from_fraction(fraction_from_duty(d)), d);
        }
        assert_eq!(M.current_setpoint_ma(1e9), 32767);
        assert_eq!(M.current_setpoint_ma(-1e9), -32767);
        assert_eq!(M.current_setpoint_ma(f64::NAN), 0);
        assert_eq!(M.duty_for_torque(f64::NAN, 0.0), 0);
    }
}
