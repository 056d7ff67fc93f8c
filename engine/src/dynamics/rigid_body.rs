//! Rigid-body step, thesis Eq 3.6 (MODEL §1): `ẋ = v`, `m v̇ = F R e_z − m g e_z − c v + f_ext`,
//! `Ṙ = R ŵ`, `J ẇ = T − w × J w` (plus the rotor gyroscopic and spin-up reaction torques),
//! first-order motor lag, and a ground plane at z = 0.
//!
//! Integrator (chosen for ≈ 100 ns per vehicle-step; RK4 would need four wrench evaluations):
//! * translation: forces held over the step, `x += v Δt + ½ a Δt²`, `v += a Δt`, exact for a
//!   constant force (free fall and hover are exact);
//! * rotation: a semi-implicit Lie–Euler step on the body angular momentum `L_b = J w`:
//!   kick `L_b += T Δt`, rotate the attitude by `w' Δt` with `w' = J⁻¹ L_b`, then express `L_b` in
//!   the new body frame with the *same* incremental rotation. Torque-free, `R L_b` is then
//!   conserved to round-off and `‖L_b‖` exactly, whatever the step; the `w × J w` term of Eq 3.6
//!   is what the frame change produces. The unit quaternion is renormalised every step.

use super::propellers::{SPIN, body_wrench};
use super::{QuadState, QuadrotorConfig};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

/// Rotor angular momentum along body z, `J_r Σ s_m ω_m` [N·m·s].
#[inline]
fn rotor_momentum(p: &QuadrotorConfig, w: &[f64; 4]) -> f64 {
    p.rotor_inertia_kgm2 * (SPIN[0] * w[0] + SPIN[1] * w[1] + SPIN[2] * w[2] + SPIN[3] * w[3])
}

/// The heading-only part of an attitude (twist about world z), used to level a grounded vehicle.
#[inline]
fn level(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let (w, z) = (q.w, q.k);
    let n2 = w * w + z * z;
    if n2 < 1e-12 {
        // Upside down: any heading will do.
        UnitQuaternion::identity()
    } else {
        let inv = n2.sqrt().recip();
        UnitQuaternion::new_unchecked(Quaternion::new(w * inv, 0.0, 0.0, z * inv))
    }
}

/// Advance one physics step of `dt` \[s\].
///
/// `omega_cmd` are the commanded rotor speeds [rad/s] (clipped to the motor limits here too);
/// `thrust_factor` the per-rotor multiplicative noise from [`super::PropellerNoise`];
/// `f_ext_w` an extra world force \[N\] (walls, disturbances; usually zero).
///
/// Ground plane z = 0: a vehicle whose net vertical force is downwards while on it rests
/// (no penetration, no bounce), is levelled (landing legs) and does not rotate; static friction
/// (`ground_friction`) holds it unless the horizontal force is larger, then it slides against
/// kinetic friction. A touchdown stops the vertical velocity.
#[inline]
pub fn step(
    p: &QuadrotorConfig,
    s: &mut QuadState,
    omega_cmd: &[f64; 4],
    thrust_factor: &[f64; 4],
    f_ext_w: &Vector3<f64>,
    dt: f64,
) {
    step_with(
        p,
        &StepConsts::new(p, dt),
        s,
        omega_cmd,
        thrust_factor,
        f_ext_w,
    );
}

/// The step length and what [`step`] derives from it and the parameters, for [`step_with`]: five
/// divisions per vehicle-step otherwise, on the step's dependency chain. Computed by the same
/// operations on the same operands, so [`step_with`] gives [`step`]'s result bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepConsts {
    /// Step length Δt [s].
    dt: f64,
    /// Motor lag factor of the backward Euler step, `Δt / (τ + Δt)`.
    alpha: f64,
    /// `1 / m` [1/kg].
    inv_m: f64,
    /// `m g` [N].
    weight: f64,
    /// `J⁻¹` (diagonal) [1/(kg m²)].
    inv_j: Vector3<f64>,
}

impl StepConsts {
    /// The constants of `p` for steps of `dt` \[s\].
    pub fn new(p: &QuadrotorConfig, dt: f64) -> Self {
        let j = &p.inertia_kgm2;
        Self {
            dt,
            alpha: dt / (p.motor_time_constant_s + dt),
            inv_m: 1.0 / p.mass_kg,
            weight: p.mass_kg * p.gravity_mps2,
            inv_j: Vector3::new(1.0 / j[0], 1.0 / j[1], 1.0 / j[2]),
        }
    }
}

/// [`step`] by `c.dt` with its constants computed once (`c` = [`StepConsts::new`] of `p`).
#[inline]
pub fn step_with(
    p: &QuadrotorConfig,
    c: &StepConsts,
    s: &mut QuadState,
    omega_cmd: &[f64; 4],
    thrust_factor: &[f64; 4],
    f_ext_w: &Vector3<f64>,
) {
    let dt = c.dt;
    // Motor lag, backward Euler of `τ ω̇ = ω_cmd − ω` (stable for any dt, no exp).
    let alpha = c.alpha;
    let h_old = rotor_momentum(p, &s.rotor_omega);
    for (w, cmd) in s.rotor_omega.iter_mut().zip(omega_cmd) {
        *w += alpha * (cmd.clamp(p.omega_min_rads, p.omega_max_rads) - *w);
    }
    let h_new = rotor_momentum(p, &s.rotor_omega);

    let (thrust, mut torque_b) = body_wrench(p, &s.rotor_omega, thrust_factor);
    // Rotor gyroscopic torque −w × (0,0,h) and the reaction to the rotors' spin-up −ḣ e_z
    // (total angular momentum of body + rotors is what the motors cannot change).
    let w = s.omega_b;
    torque_b.x -= w.y * h_new;
    torque_b.y += w.x * h_new;
    torque_b.z -= (h_new - h_old) / dt;

    // Thrust direction R e_z (third column of R), from the quaternion without trig.
    let q = s.q_wb.quaternion();
    let (qw, qx, qy, qz) = (q.w, q.i, q.j, q.k);
    let ez_w = Vector3::new(
        2.0 * (qx * qz + qw * qy),
        2.0 * (qy * qz - qw * qx),
        1.0 - 2.0 * (qx * qx + qy * qy),
    );
    let (inv_m, weight) = (c.inv_m, c.weight);
    // Every force but gravity and ground reaction.
    let mut f_w = ez_w * thrust - s.vel_w * p.linear_drag_ns_per_m + f_ext_w;

    let grounded = s.pos_w.z <= 0.0 && f_w.z <= weight;
    if grounded {
        // Resting on the ground: normal force balances the vertical load.
        let normal = weight - f_w.z;
        let fh = f_w.xy();
        let fh_n = fh.norm();
        let vh = s.vel_w.xy();
        let vh_n = vh.norm();
        let friction = p.ground_friction * normal;
        if vh_n < 1e-9 && fh_n <= friction {
            s.vel_w = Vector3::zeros();
        } else {
            // Kinetic friction opposes sliding; it may stop the slide within the step.
            let dir = if vh_n > 1e-9 { vh / vh_n } else { fh / fh_n };
            let a_h = (fh - dir * friction) * inv_m;
            let v_new = vh + a_h * dt;
            let v_new = if v_new.dot(&dir) <= 0.0 {
                nalgebra::Vector2::zeros()
            } else {
                v_new
            };
            s.pos_w.x += 0.5 * (vh.x + v_new.x) * dt;
            s.pos_w.y += 0.5 * (vh.y + v_new.y) * dt;
            s.vel_w = Vector3::new(v_new.x, v_new.y, 0.0);
        }
        s.pos_w.z = 0.0;
        s.omega_b = Vector3::zeros();
        s.q_wb = level(&s.q_wb);
        return;
    }

    // Translation: force held over the step.
    f_w.z -= weight;
    let a_w = f_w * inv_m;
    s.pos_w += (s.vel_w + a_w * (0.5 * dt)) * dt;
    s.vel_w += a_w * dt;
    if s.pos_w.z < 0.0 {
        // Touchdown: no penetration, no bounce.
        s.pos_w.z = 0.0;
        s.vel_w.z = 0.0;
    }

    // Rotation: semi-implicit Lie–Euler on L_b (see the module comment). The increment
    // dq ∝ (1, w' Δt/2) is left unnormalised: q ⊗ dq is normalised once, and L_b is rotated by
    // dq⁻¹ with dq's own norm, so both see exactly the same rotation.
    let j = &p.inertia_kgm2;
    let inv_j = c.inv_j;
    let l_b = Vector3::new(j[0] * w.x, j[1] * w.y, j[2] * w.z) + torque_b * dt;
    let h = l_b.component_mul(&inv_j) * (0.5 * dt);
    let q_new = *s.q_wb.quaternion() * Quaternion::new(1.0, h.x, h.y, h.z);
    s.q_wb = UnitQuaternion::new_unchecked(q_new * q_new.norm_squared().sqrt().recip());
    // Rᵀ(p) v for p = (1, h)/n: v − (2/n²) h × v + (2/n²) h × (h × v), n² = 1 + |h|².
    let k = 2.0 / (1.0 + h.norm_squared());
    let hxl = h.cross(&l_b);
    let l_new = l_b + (h.cross(&hxl) - hxl) * k;
    s.omega_b = l_new.component_mul(&inv_j);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::{PropellerNoise, rotor_thrusts};
    use crate::rng::{Purpose, stream};

    const ONE: [f64; 4] = [1.0; 4];

    fn airborne(z: f64) -> QuadState {
        QuadState::at_rest(Vector3::new(0.0, 0.0, z), 0.3)
    }

    fn hover_state(p: &QuadrotorConfig, z: f64) -> QuadState {
        let mut s = airborne(z);
        s.rotor_omega = [p.hover_omega_rads(); 4];
        s
    }

    #[test]
    fn hover_needs_total_thrust_mg() {
        let p = QuadrotorConfig::default();
        let w = [p.hover_omega_rads(); 4];
        let f: f64 = rotor_thrusts(&p, &w, &ONE).iter().sum();
        assert!((f - p.mass_kg * p.gravity_mps2).abs() < 1e-12);
        let (_, t) = body_wrench(&p, &w, &ONE);
        assert!(t.norm() < 1e-15);
        let mut s = hover_state(&p, 2.0);
        let s0 = s;
        for _ in 0..2000 {
            step(&p, &mut s, &w, &ONE, &Vector3::zeros(), 1e-3);
        }
        assert!((s.pos_w - s0.pos_w).norm() < 1e-9, "{:?}", s.pos_w);
        assert!(s.vel_w.norm() < 1e-9 && s.omega_b.norm() < 1e-12);
        assert!(s.q_wb.angle_to(&s0.q_wb) < 1e-12);
    }

    #[test]
    fn free_fall_accelerates_at_g() {
        let p = QuadrotorConfig::default();
        let mut s = airborne(100.0);
        s.vel_w = Vector3::zeros();
        let mut p0 = p.clone();
        p0.linear_drag_ns_per_m = 0.0;
        for _ in 0..1000 {
            step(&p0, &mut s, &[0.0; 4], &ONE, &Vector3::zeros(), 1e-3);
        }
        let drop = 100.0 - s.pos_w.z;
        assert!((drop - 0.5 * p.gravity_mps2).abs() < 1e-9, "drop {drop}");
        assert!((s.vel_w.z + p.gravity_mps2).abs() < 1e-9);
        // With drag the fall is slower, never faster.
        let mut s = airborne(100.0);
        for _ in 0..1000 {
            step(&p, &mut s, &[0.0; 4], &ONE, &Vector3::zeros(), 1e-3);
        }
        assert!(100.0 - s.pos_w.z < drop && 100.0 - s.pos_w.z > 0.95 * drop);
    }

    #[test]
    fn roll_torque_gives_roll_rate_and_front_thrust_lifts_the_nose() {
        let p = QuadrotorConfig {
            motor_time_constant_s: 0.0,
            ..Default::default()
        };
        let h = p.hover_omega_rads();
        // More thrust on the left (4) than the right (2): T_x > 0 → roll rate > 0.
        let mut s = hover_state(&p, 5.0);
        for _ in 0..50 {
            step(
                &p,
                &mut s,
                &[h, h - 20.0, h, h + 20.0],
                &ONE,
                &Vector3::zeros(),
                1e-3,
            );
        }
        // (The pair also adds a little yaw torque, hence a tiny ω_y through w × J w.)
        assert!(
            s.omega_b.x > 0.1 && s.omega_b.y.abs() < 1e-3 * s.omega_b.x,
            "{:?}",
            s.omega_b
        );
        let (phi, _, _) = s.q_wb.euler_angles();
        assert!(phi > 0.0);
        // More thrust on the front (1): negative pitch rate, θ < 0, body x points upwards.
        let mut s = hover_state(&p, 5.0);
        for _ in 0..50 {
            step(
                &p,
                &mut s,
                &[h + 20.0, h, h - 20.0, h],
                &ONE,
                &Vector3::zeros(),
                1e-3,
            );
        }
        assert!(s.omega_b.y < -0.1, "{:?}", s.omega_b);
        let nose_w = s.q_wb * Vector3::x();
        assert!(nose_w.z > 0.0, "nose {nose_w:?}");
        let (_, theta, _) = s.q_wb.euler_angles();
        assert!(theta < 0.0);
    }

    #[test]
    fn spin_pattern_yaws_positively() {
        let p = QuadrotorConfig {
            motor_time_constant_s: 0.0,
            rotor_inertia_kgm2: 0.0,
            ..Default::default()
        };
        let h = p.hover_omega_rads();
        let mut s = hover_state(&p, 5.0);
        // Raising ω2, ω4 against ω1, ω3 at constant thrust (Eq 3.3): T_z > 0.
        for _ in 0..100 {
            step(
                &p,
                &mut s,
                &[h - 20.0, h + 20.0, h - 20.0, h + 20.0],
                &ONE,
                &Vector3::zeros(),
                1e-3,
            );
        }
        assert!(
            s.omega_b.z > 0.0 && s.omega_b.xy().norm() < 1e-9,
            "{:?}",
            s.omega_b
        );
        // With rotor inertia the spin-up reaction opposes it at first but the sign after the
        // transient is the same (drag torque persists, the reaction is transient).
        let p2 = QuadrotorConfig::default();
        let mut s = hover_state(&p2, 5.0);
        for _ in 0..300 {
            step(
                &p2,
                &mut s,
                &[h - 20.0, h + 20.0, h - 20.0, h + 20.0],
                &ONE,
                &Vector3::zeros(),
                1e-3,
            );
        }
        assert!(s.omega_b.z > 0.0);
    }

    #[test]
    fn torque_free_spin_conserves_angular_momentum() {
        let p = QuadrotorConfig {
            inertia_kgm2: [0.005, 0.007, 0.012],
            linear_drag_ns_per_m: 0.0,
            rotor_inertia_kgm2: 0.0,
            drag_coeff: 0.0,
            ..Default::default()
        };
        let mut s = airborne(1e6);
        // Mostly about the intermediate axis, perturbed: it tumbles (Dzhanibekov).
        s.omega_b = Vector3::new(0.05, 6.0, 0.05);
        let j = p.inertia_kgm2;
        let l_w = |s: &QuadState| {
            s.q_wb * Vector3::new(j[0] * s.omega_b.x, j[1] * s.omega_b.y, j[2] * s.omega_b.z)
        };
        let energy = |s: &QuadState| {
            0.5 * (j[0] * s.omega_b.x.powi(2)
                + j[1] * s.omega_b.y.powi(2)
                + j[2] * s.omega_b.z.powi(2))
        };
        let (l0, e0) = (l_w(&s), energy(&s));
        let mut max_axis_change: f64 = 0.0;
        for _ in 0..5000 {
            step(&p, &mut s, &[0.0; 4], &ONE, &Vector3::zeros(), 1e-3);
            max_axis_change = max_axis_change.max((s.omega_b.y - 6.0).abs());
        }
        assert!(
            max_axis_change > 3.0,
            "no tumbling: the test would be trivial"
        );
        let rel = (l_w(&s) - l0).norm() / l0.norm();
        assert!(rel < 1e-9, "angular momentum drift {rel}");
        let e_rel = (energy(&s) - e0).abs() / e0;
        assert!(e_rel < 0.02, "energy drift {e_rel}");
    }

    #[test]
    fn ground_holds_a_resting_vehicle_and_takeoff_lifts_it() {
        let p = QuadrotorConfig::default();
        let mut s = QuadState::at_rest(Vector3::new(1.0, 2.0, 0.0), 0.5);
        let s0 = s;
        // Motors off, and then below hover thrust with a differential (torque) command.
        for _ in 0..1000 {
            step(&p, &mut s, &[0.0; 4], &ONE, &Vector3::zeros(), 1e-3);
        }
        let h = p.hover_omega_rads();
        for _ in 0..1000 {
            step(
                &p,
                &mut s,
                &[0.9 * h, 0.8 * h, 0.9 * h, 0.95 * h],
                &ONE,
                &Vector3::zeros(),
                1e-3,
            );
        }
        assert_eq!(s.pos_w, s0.pos_w);
        assert_eq!(s.vel_w, Vector3::zeros());
        assert!(s.q_wb.angle_to(&s0.q_wb) < 1e-12);
        // Take-off thrust lifts it.
        for _ in 0..1000 {
            step(&p, &mut s, &[1.1 * h; 4], &ONE, &Vector3::zeros(), 1e-3);
        }
        assert!(s.pos_w.z > 0.5 && s.vel_w.z > 0.0, "{:?}", s.pos_w);
        // Falling back: no penetration, no bounce, then it rests.
        for _ in 0..3000 {
            step(&p, &mut s, &[0.0; 4], &ONE, &Vector3::zeros(), 1e-3);
            assert!(s.pos_w.z >= 0.0);
        }
        assert_eq!(s.pos_w.z, 0.0);
        assert_eq!(s.vel_w, Vector3::zeros());
        // A push weaker than friction does not move it.
        let push = Vector3::new(0.5 * p.ground_friction * p.hover_thrust_n(), 0.0, 0.0);
        let before = s.pos_w;
        step(&p, &mut s, &[0.0; 4], &ONE, &push, 1e-3);
        assert_eq!(s.pos_w, before);
    }

    #[test]
    fn noisy_hover_state_stays_finite() {
        let p = QuadrotorConfig::default();
        let mut rng = stream(5, 0, Purpose::ThrustNoise);
        let mut noise = PropellerNoise::new(0.05, 0.02);
        let mut s = hover_state(&p, 3.0);
        for k in 0..200 {
            let f = noise.factors(k as f64 * 1e-3, &mut rng);
            step(
                &p,
                &mut s,
                &[p.hover_omega_rads(); 4],
                &f,
                &Vector3::zeros(),
                1e-3,
            );
        }
        assert!(s.is_finite());
        assert!(s.vel_w.norm() > 0.0);
    }
}
