//! Quadrotor platform parameters (MODEL §1, thesis §3.2 Eqs 3.1–3.6). The thesis gives none for
//! its simulated platform (an untuned Webots model), so these are a Hummingbird-class choice.

use crate::issue::{Checks, ConfigIssue};
use nalgebra::Matrix4;
use serde::{Deserialize, Serialize};

/// Physical parameters of one quadrotor. Propellers 1–4 sit at front (+x), right (−y),
/// rear (−x) and left (+y) of the body frame, at distance `arm_m` from the centre.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorConfig {
    /// Total mass with battery and sensor payload \[kg\]. Domain: [0.001, 1000].
    pub mass_kg: f64,
    /// Distance from the centre of mass to each rotor axis \[m\]. Domain: (0, 10].
    pub arm_m: f64,
    /// Diagonal of the body inertia tensor (x, y, z) [kg·m²]. Domain: each in [1e-6, 1000].
    pub inertia_kgm2: [f64; 3],
    /// Thrust coefficient b of `F_m = b ω_m²` (Eq 3.1) [N/(rad/s)²]. Domain: (0, 1], and the
    /// mixer's effectiveness matrix ([`effectiveness`](Self::effectiveness)) invertible.
    pub thrust_coeff: f64,
    /// Drag-torque coefficient d of `τ_m = d ω_m²` (Eq 3.3) [N·m/(rad/s)²]. Domain: (0, 1] (0
    /// leaves yaw uncontrollable: the effectiveness matrix is singular).
    pub drag_coeff: f64,
    /// Inertia of one rotor (motor bell + propeller) about its axis, for the gyroscopic and
    /// rotor-acceleration reaction torques [kg·m²]. Domain: [0, 1].
    pub rotor_inertia_kgm2: f64,
    /// Lowest rotor speed [rad/s]. Domain: [0, `omega_max_rads`).
    pub omega_min_rads: f64,
    /// Highest rotor speed [rad/s]. Domain: (`omega_min_rads`, 1e5].
    pub omega_max_rads: f64,
    /// First-order motor time constant \[s\]; 0 makes rotor speeds follow commands instantly.
    /// Domain: [0, 10] (the lag is integrated implicitly, so any τ ≥ 0 is stable).
    pub motor_time_constant_s: f64,
    /// Isotropic linear aerodynamic drag on the body, `F = −c v_w` [N/(m/s)]. Domain: [0, 1000].
    pub linear_drag_ns_per_m: f64,
    /// Gravitational acceleration [m/s²]. Domain: (0, 100].
    pub gravity_mps2: f64,
    /// Static-friction coefficient of the ground plane z = 0: a grounded vehicle slides only if
    /// its horizontal force exceeds this times the normal force [-]. Domain: [0, 10].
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
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `vehicle`): each key's domain (its doc comment), then the derived invariants — rotor
    /// speeds ordered, and the mixer's effectiveness matrix invertible (b, d and the arm
    /// non-zero and of magnitudes whose product does not underflow).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        // Lower bounds \[chosen\]: a tenth of the lightest quadrotors flown (≈ 30 g, inertia
        // ≈ 1e-5 kg·m²); below them the rigid body's time constants fall under any physics step.
        c.within("mass_kg", self.mass_kg, 1.0e-3, 1.0e3, "a mass in kg");
        c.positive("arm_m", self.arm_m, 10.0, "an arm length in m");
        c.all_within(
            "inertia_kgm2",
            &self.inertia_kgm2,
            1.0e-6,
            1.0e3,
            "moments of inertia in kg·m²",
        );
        c.positive(
            "thrust_coeff",
            self.thrust_coeff,
            1.0,
            "a thrust coefficient",
        );
        c.positive(
            "drag_coeff",
            self.drag_coeff,
            1.0,
            "a drag-torque coefficient",
        );
        c.within(
            "rotor_inertia_kgm2",
            self.rotor_inertia_kgm2,
            0.0,
            1.0,
            "a rotor inertia in kg·m²",
        );
        c.within(
            "omega_min_rads",
            self.omega_min_rads,
            0.0,
            1.0e5,
            "a rotor speed in rad/s",
        );
        c.positive(
            "omega_max_rads",
            self.omega_max_rads,
            1.0e5,
            "a rotor speed in rad/s",
        );
        c.within(
            "motor_time_constant_s",
            self.motor_time_constant_s,
            0.0,
            10.0,
            "a time constant in s",
        );
        c.within(
            "linear_drag_ns_per_m",
            self.linear_drag_ns_per_m,
            0.0,
            1.0e3,
            "a drag coefficient in N/(m/s)",
        );
        c.positive(
            "gravity_mps2",
            self.gravity_mps2,
            100.0,
            "an acceleration in m/s²",
        );
        c.within(
            "ground_friction",
            self.ground_friction,
            0.0,
            10.0,
            "a friction coefficient",
        );
        let mut out = c.finish();
        if !out.is_empty() {
            return out;
        }
        if !(self.omega_min_rads < self.omega_max_rads) {
            out.push(ConfigIssue::new(
                "omega_min_rads",
                format!(
                    "a rotor speed below vehicle.omega_max_rads = {}",
                    self.omega_max_rads
                ),
                self.omega_min_rads.to_string(),
            ));
        }
        if !self
            .effectiveness()
            .try_inverse()
            .is_some_and(|a| a.iter().all(|x| x.is_finite()))
        {
            out.push(ConfigIssue::new(
                "thrust_coeff",
                "thrust_coeff, drag_coeff and arm_m whose mixer effectiveness matrix (Eqs 3.1, 3.3) \
                 is invertible",
                format!(
                    "thrust_coeff {}, drag_coeff {}, arm_m {}",
                    self.thrust_coeff, self.drag_coeff, self.arm_m
                ),
            ));
        }
        out
    }

    /// The effectiveness matrix E of Eqs 3.1, 3.3 and `r_m × F_m`: `(F, τx, τy, τz) = E · ω²`
    /// (PX4's split: the mixer allocates with E⁻¹).
    pub fn effectiveness(&self) -> Matrix4<f64> {
        let (b, d) = (self.thrust_coeff, self.drag_coeff);
        let r = self.rotor_positions_b();
        // Yaw row of Eq 3.3: rotors 1, 3 react −d, rotors 2, 4 +d.
        let yaw = [-d, d, -d, d];
        let mut e = Matrix4::zeros();
        for m in 0..4 {
            // τ = r × (0, 0, b ω²): τx = r_y b ω², τy = −r_x b ω².
            e[(0, m)] = b;
            e[(1, m)] = r[m][1] * b;
            e[(2, m)] = -r[m][0] * b;
            e[(3, m)] = yaw[m];
        }
        e
    }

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
    fn the_issues_examples_are_refused_and_the_defaults_pass() {
        assert!(QuadrotorConfig::default().issues().is_empty());
        let bad = |f: &dyn Fn(&mut QuadrotorConfig)| {
            let mut c = QuadrotorConfig::default();
            f(&mut c);
            c.issues().into_iter().map(|i| i.key).collect::<Vec<_>>()
        };
        assert_eq!(bad(&|c| c.drag_coeff = 0.0), ["drag_coeff"]);
        assert_eq!(
            bad(&|c| c.motor_time_constant_s = -0.02),
            ["motor_time_constant_s"]
        );
        assert_eq!(
            bad(&|c| c.omega_min_rads = f64::INFINITY),
            ["omega_min_rads"]
        );
        assert_eq!(bad(&|c| c.thrust_coeff = f64::INFINITY), ["thrust_coeff"]);
        assert_eq!(bad(&|c| c.gravity_mps2 = -1e308), ["gravity_mps2"]);
        assert_eq!(bad(&|c| c.inertia_kgm2[2] = f64::NAN), ["inertia_kgm2"]);
        // Derived: ω_min < ω_max, and E invertible (b·d·arm² underflows here).
        assert_eq!(bad(&|c| c.omega_min_rads = 600.0), ["omega_min_rads"]);
        assert_eq!(
            bad(&|c| {
                c.thrust_coeff = 1e-200;
                c.drag_coeff = 1e-200;
            }),
            ["thrust_coeff"]
        );
    }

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
