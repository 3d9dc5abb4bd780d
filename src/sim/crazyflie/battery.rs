//! The battery behind `pm.vbat`: a 1S LiPo whose terminal voltage sags under the motors'
//! load and falls as charge is drawn.
//!
//! Model: open-circuit voltage from a typical LiPo discharge curve of the state of charge,
//! less an ohmic drop and a first-order polarization (RC) drop, both driven by the current.
//! The current is the electronics' draw plus the motors' electrical power over the voltage,
//! with each motor's power scaling as thrust^1.5 (momentum theory). The defaults are the
//! Crazyflie 2.1's stock 250 mAh cell and about 7 W of motor power in hover, which gives the
//! advertised ~7 minutes of flight; they are estimates, not a measured identification.

use serde::{Deserialize, Serialize};

/// `PM_BAT_LOW_VOLTAGE`: below this pm.state reports low power.
pub const LOW_VOLTAGE: f64 = 3.2;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BatteryConfig {
    pub capacity_mah: f64,
    /// State of charge at boot, 0..=1.
    pub initial_charge: f64,
    /// Ohmic internal resistance, Ω.
    pub internal_resistance: f64,
    /// Polarization resistance, Ω, and its time constant, s.
    pub polarization_resistance: f64,
    pub polarization_time_constant: f64,
    /// Draw of the electronics with the motors off, A.
    pub electronics_current: f64,
    /// Electrical power of all four motors at hover thrust, W.
    pub hover_power: f64,
}

impl Default for BatteryConfig {
    fn default() -> Self {
        Self {
            capacity_mah: 250.0,
            initial_charge: 0.95,
            internal_resistance: 0.10,
            polarization_resistance: 0.05,
            polarization_time_constant: 5.0,
            electronics_current: 0.07,
            hover_power: 7.0,
        }
    }
}

/// Open-circuit voltage of a 1S LiPo against state of charge (typical curve).
const OCV: [(f64, f64); 12] = [
    (0.00, 3.00),
    (0.05, 3.45),
    (0.10, 3.60),
    (0.20, 3.68),
    (0.30, 3.72),
    (0.40, 3.75),
    (0.50, 3.79),
    (0.60, 3.84),
    (0.70, 3.90),
    (0.80, 3.98),
    (0.90, 4.08),
    (1.00, 4.20),
];

fn open_circuit_voltage(charge: f64) -> f64 {
    let c = charge.clamp(0.0, 1.0);
    for w in OCV.windows(2) {
        let ((c0, v0), (c1, v1)) = (w[0], w[1]);
        if c <= c1 {
            return v0 + (v1 - v0) * (c - c0) / (c1 - c0);
        }
    }
    OCV[OCV.len() - 1].1
}

#[derive(Debug, Clone)]
pub struct Battery {
    config: BatteryConfig,
    charge: f64,
    polarization: f64,
    current: f64,
    voltage: f64,
}

impl Battery {
    pub fn new(config: BatteryConfig) -> Self {
        let charge = config.initial_charge.clamp(0.0, 1.0);
        let current = config.electronics_current;
        Self {
            config,
            charge,
            polarization: current * config.polarization_resistance,
            current,
            voltage: open_circuit_voltage(charge)
                - current * (config.internal_resistance + config.polarization_resistance),
        }
    }

    /// Draws current for `dt` with the given motor forces; `hover_force` is one motor's
    /// share of the weight, N.
    pub fn step(&mut self, motors: &[f64; 4], hover_force: f64, dt: f64) {
        let c = &self.config;
        let per_motor = c.hover_power / 4.0;
        let power: f64 = motors
            .iter()
            .map(|f| per_motor * (f.max(0.0) / hover_force).powf(1.5))
            .sum();
        self.current = c.electronics_current + power / self.voltage.max(2.5);
        self.charge = (self.charge - self.current * dt / (c.capacity_mah * 3.6)).max(0.0);
        let tau = c.polarization_time_constant.max(dt);
        self.polarization +=
            (self.current * c.polarization_resistance - self.polarization) * dt / tau;
        self.voltage = open_circuit_voltage(self.charge)
            - self.current * c.internal_resistance
            - self.polarization;
    }

    /// Terminal voltage, V (`pm.vbat`).
    pub fn voltage(&self) -> f64 {
        self.voltage
    }

    /// Current drawn, A.
    pub fn current(&self) -> f64 {
        self.current
    }

    /// State of charge, 0..=1.
    pub fn charge(&self) -> f64 {
        self.charge
    }

    /// `pm.state`: 0 on battery, 3 low power.
    pub fn pm_state(&self) -> i8 {
        if self.voltage < LOW_VOLTAGE { 3 } else { 0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_empties_the_default_cell_in_about_seven_minutes() {
        let mut b = Battery::new(BatteryConfig {
            initial_charge: 1.0,
            ..BatteryConfig::default()
        });
        let hover = 0.029 * 9.81 / 4.0;
        let mut t = 0.0;
        while b.charge() > 0.0 && t < 1200.0 {
            b.step(&[hover; 4], hover, 0.1);
            t += 0.1;
        }
        assert!((360.0..540.0).contains(&t), "flight time {t} s");
    }
}
