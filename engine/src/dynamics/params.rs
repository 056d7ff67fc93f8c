//! Quadrotor platform parameters (MODEL §1, thesis §3.2 Eqs 3.1–3.6). The thesis gives none for
//! its simulated platform (an untuned Webots model), so these are a Hummingbird-class choice.

use serde::{Deserialize, Serialize};

/// Physical parameters of one quadrotor. Propellers 1–4 sit at front (+x), right (−y),
/// rear (−x) and left (+y) of the body frame, at distance `arm_m` from the centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorConfig {
    /// Total mass with battery and sensor payload \[kg\].
    pub mass_kg: f64,
    /// Distance from the centre of mass to each rotor axis \[m\].
    pub arm_m: f64,
    /// Diagonal of the body inertia tensor (x, y, z) [kg·m²].
    pub inertia_kgm2: [f64; 3],
    /// Thrust coefficient b of `F_m = b ω_m²` (Eq 3.1) [N/(rad/s)²].
    pub thrust_coeff: f64,
    /// Drag-torque coefficient d of `τ_m = d ω_m²` (Eq 3.3) [N·m/(rad/s)²].
    pub drag_coeff: f64,
    /// Inertia of one rotor (motor bell + propeller) about its axis, for the gyroscopic and
    /// rotor-acceleration reaction torques [kg·m²].
    pub rotor_inertia_kgm2: f64,
    /// Lowest rotor speed [rad/s].
    pub omega_min_rads: f64,
    /// Highest rotor speed [rad/s].
    pub omega_max_rads: f64,
    /// First-order motor time constant \[s\]; 0 makes rotor speeds follow commands instantly.
    pub motor_time_constant_s: f64,
    /// Isotropic linear aerodynamic drag on the body, `F = −c v_w` [N/(m/s)].
    pub linear_drag_ns_per_m: f64,
    /// Gravitational acceleration [m/s²].
    pub gravity_mps2: f64,
    /// Static-friction coefficient of the ground plane z = 0: a grounded vehicle slides only if
    /// its horizontal force exceeds this times the normal force [-].
    pub ground_friction: f64,
}

impl Default for QuadrotorConfig {
    fn default() -> Self {
        Self {
            // [chosen] AscTec Hummingbird ≈ 0.40 kg with battery (thesis §6.2.1, L8303) plus the IR
            // system (110–200 g, §5.1) and camera (63 g): ≈ 0.65 kg. RotorS's Hummingbird model
            // uses 0.68 kg.
            mass_kg: 0.65,
            // [chosen] Hummingbird arm length (RotorS `hummingbird.xacro`: 0.17 m).
            arm_m: 0.17,
            // [chosen] RotorS Hummingbird inertia; z about 1.7× x/y as for a flat cross frame.
            inertia_kgm2: [0.007, 0.007, 0.012],
            // [chosen] RotorS Hummingbird motor constant.
            thrust_coeff: 8.548_58e-6,
            // [chosen] RotorS moment constant 0.016 m times the thrust coefficient.
            drag_coeff: 0.016 * 8.548_58e-6,
            // [chosen] 8" propeller + bell, ≈ 10 g at ≈ 5 cm radius of gyration.
            rotor_inertia_kgm2: 2.5e-5,
            // [chosen] motors may stop (the DOWN state turns them off); the autopilot keeps an
            // in-flight minimum through its own thrust floor.
            omega_min_rads: 0.0,
            // [chosen] hover (≈ 432 rad/s) needs ≈ 59 % of the maximum total thrust
            // (thrust-to-weight ≈ 1.7, a Hummingbird near its 200 g rated payload). RotorS's
            // 838 rad/s would give T/W ≈ 3.6, more margin than a loaded vehicle has.
            omega_max_rads: 560.0,
            // [chosen] RotorS uses 12.5 ms (spin-up) / 25 ms (spin-down); one value in between.
            motor_time_constant_s: 0.02,
            // [chosen] small rotor/body drag: 0.1 N at 1 m/s ≈ 0.15 m/s², a slow disturbance
            // the self-state KF (Eq 4.2) absorbs; the thesis did not model drag.
            linear_drag_ns_per_m: 0.1,
            // [chosen] standard gravity.
            gravity_mps2: 9.81,
            // [chosen] landing legs on a floor.
            ground_friction: 0.8,
        }
    }
}

impl QuadrotorConfig {
    /// Total thrust that balances gravity, `m g` \[N\].
    #[inline]
    pub fn hover_thrust_n(&self) -> f64 {
        self.mass_kg * self.gravity_mps2
    }

    /// Total thrust with every rotor at `omega_max_rads` (Eq 3.1) \[N\].
    #[inline]
    pub fn max_total_thrust_n(&self) -> f64 {
        4.0 * self.thrust_coeff * self.omega_max_rads * self.omega_max_rads
    }

    /// Rotor speed at which the four equal rotors hover [rad/s].
    #[inline]
    pub fn hover_omega_rads(&self) -> f64 {
        (self.hover_thrust_n() / (4.0 * self.thrust_coeff)).sqrt()
    }

    /// Body-frame positions r_m of the rotor hubs, propellers 1–4 = front, right, rear, left.
    #[inline]
    pub fn rotor_positions_b(&self) -> [[f64; 3]; 4] {
        let l = self.arm_m;
        [[l, 0.0, 0.0], [0.0, -l, 0.0], [-l, 0.0, 0.0], [0.0, l, 0.0]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hover_is_well_inside_motor_limits() {
        let p = QuadrotorConfig::default();
        let frac = p.hover_thrust_n() / p.max_total_thrust_n();
        assert!(
            (0.55..0.65).contains(&frac),
            "hover at {frac} of max thrust"
        );
        assert!(p.hover_omega_rads() < 0.8 * p.omega_max_rads);
    }
}
