//! Closed-loop tests of the auto-pilot on the true dynamics (Eq 3.6 + Eq 4.1 + attitude loop +
//! mixer), with ideal measurements of the true state.

use super::*;
use crate::dynamics::{self, PropellerNoise, QuadState};
use crate::math::world_to_flying;
use crate::rng::{Purpose, stream};
use nalgebra::{Vector2, Vector3};
use rand_chacha::ChaCha8Rng;

struct Rig {
    qp: QuadrotorConfig,
    ap: Autopilot,
    s: QuadState,
    noise: PropellerNoise,
    rng: ChaCha8Rng,
    t: f64,
    dt: f64,
}

impl Rig {
    fn new(physics_hz: f64, noise_frac: f64, s: QuadState) -> Self {
        let qp = QuadrotorConfig::default();
        let ap = Autopilot::new(&AutopilotConfig::default(), &qp);
        Self {
            qp,
            ap,
            s,
            noise: PropellerNoise::new(noise_frac, 0.02),
            rng: stream(11, 0, Purpose::ThrustNoise),
            t: 0.0,
            dt: 1.0 / physics_hz,
        }
    }

    fn hovering(physics_hz: f64, noise_frac: f64, z: f64, yaw: f64) -> Self {
        let qp = QuadrotorConfig::default();
        let mut s = QuadState::at_rest(Vector3::new(0.0, 0.0, z), yaw);
        s.rotor_omega = [qp.hover_omega_rads(); 4];
        Self::new(physics_hz, noise_frac, s)
    }

    /// (z, v_l) of the true state in the flying frame.
    fn vel_l(&self) -> Vector3<f64> {
        world_to_flying(crate::math::yaw(&self.s.q_wb), &self.s.vel_w)
    }

    /// One physics step with the inner loop at the physics rate; `cmd` or motors off.
    fn step(&mut self, cmd: Option<&AttitudeCommand>) {
        let omega = match cmd {
            Some(c) => {
                let (phi, theta, _) = self.s.q_wb.euler_angles();
                self.ap.inner_step(c, phi, theta, &self.s.omega_b)
            }
            None => [0.0; 4],
        };
        let f = self.noise.factors(self.t, &mut self.rng);
        dynamics::step(
            &self.qp,
            &mut self.s,
            &omega,
            &f,
            &Vector3::zeros(),
            self.dt,
        );
        self.t += self.dt;
    }

    fn accel_cmd(&self, a_l: &Vector3<f64>) -> AttitudeCommand {
        accel_to_attitude(&self.ap.params, &self.qp, a_l, &Vector3::zeros(), 0.0)
    }
}

/// Velocity step along flying-frame axis `axis` (0 = x, 1 = y) with P on the true velocity;
/// returns (time to 95 %, peak, max tilt [rad]).
fn velocity_step(axis: usize) -> (f64, f64, f64) {
    let mut rig = Rig::hovering(1000.0, 0.0, 2.0, 0.7);
    let k_v = 2.0;
    let mut t95 = f64::NAN;
    let (mut peak, mut tilt_max): (f64, f64) = (0.0, 0.0);
    for _ in 0..6000 {
        let v_l = rig.vel_l();
        let mut v_d = Vector3::zeros();
        v_d[axis] = 1.0;
        let mut a = hold_accel(&rig.ap.params, 2.0, rig.s.pos_w.z, v_l.z, &Vector2::zeros());
        a.x = k_v * (v_d.x - v_l.x);
        a.y = k_v * (v_d.y - v_l.y);
        // The drag the self-state KF would estimate as a disturbance (Eq 4.2's f).
        let f_est = -v_l * (rig.qp.linear_drag_ns_per_m / rig.qp.mass_kg);
        let cmd = accel_to_attitude(&rig.ap.params, &rig.qp, &a, &f_est, 0.0);
        rig.step(Some(&cmd));
        let v = rig.vel_l()[axis];
        peak = peak.max(v);
        if t95.is_nan() && v >= 0.95 {
            t95 = rig.t;
        }
        let (phi, theta, _) = rig.s.q_wb.euler_angles();
        tilt_max = tilt_max.max(phi.hypot(theta));
        // Cross-axis velocity stays small.
        assert!(
            rig.vel_l()[1 - axis].abs() < 0.05,
            "cross-axis {:?}",
            rig.vel_l()
        );
    }
    assert!(
        (rig.vel_l()[axis] - 1.0).abs() < 0.03,
        "final {:?}",
        rig.vel_l()
    );
    (t95, peak, tilt_max)
}

#[test]
fn velocity_step_x_and_y_reach_1_mps_within_3_s() {
    let ap = AutopilotConfig::default();
    for axis in [0, 1] {
        let (t95, peak, tilt) = velocity_step(axis);
        println!(
            "axis {axis}: t95 {t95:.3} s, peak {peak:.3} m/s, tilt {:.1}°",
            tilt.to_degrees()
        );
        assert!(t95 < 3.0, "axis {axis}: t95 = {t95}");
        assert!(peak < 1.1, "axis {axis}: overshoot peak = {peak}");
        assert!(tilt <= ap.tilt_max_deg.to_radians() * 1.05, "tilt {tilt}");
    }
}

#[test]
fn forward_acceleration_tilts_the_nose_down_and_moves_forward() {
    let mut rig = Rig::hovering(1000.0, 0.0, 2.0, -1.2);
    let cmd = rig.accel_cmd(&Vector3::new(1.0, 0.0, 0.0));
    assert!(cmd.theta_d > 0.0);
    for _ in 0..1000 {
        rig.step(Some(&cmd));
    }
    let nose_w = rig.s.q_wb * Vector3::x();
    assert!(nose_w.z < 0.0, "nose {nose_w:?}");
    let v_l = rig.vel_l();
    assert!(v_l.x > 0.5 && v_l.y.abs() < 0.02, "{v_l:?}");
}

#[test]
fn large_acceleration_respects_the_tilt_limit() {
    let mut rig = Rig::hovering(1000.0, 0.0, 5.0, 0.0);
    let ap = rig.ap.params.clone();
    let mut tilt_max: f64 = 0.0;
    for _ in 0..2000 {
        let cmd = rig.accel_cmd(&Vector3::new(15.0, -15.0, 0.0));
        rig.step(Some(&cmd));
        let (phi, theta, _) = rig.s.q_wb.euler_angles();
        tilt_max = tilt_max.max(phi.hypot(theta));
    }
    assert!(
        tilt_max < ap.tilt_max_deg.to_radians() * 1.05,
        "{}",
        tilt_max.to_degrees()
    );
    assert!(tilt_max > ap.tilt_max_deg.to_radians() * 0.9);
}

/// Hover at 1 m, hold loop every control step (40 Hz), inner loop every physics step, 5 % noise.
/// Returns the height samples at the control steps and the max |z − 1|.
fn noisy_hover(physics_hz: f64, secs: f64, lateral: bool) -> (Vec<Vector3<f64>>, f64) {
    let mut rig = Rig::hovering(physics_hz, 0.05, 1.0, 0.4);
    let per_control = (physics_hz / 40.0).round() as usize;
    let n_control = (secs * 40.0).round() as usize;
    let mut samples = Vec::with_capacity(n_control);
    let mut worst: f64 = 0.0;
    for k in 0..n_control {
        let v_l = rig.vel_l();
        let mut a = hold_accel(&rig.ap.params, 1.0, rig.s.pos_w.z, v_l.z, &v_l.xy());
        if lateral && (40..120).contains(&k) {
            a.x += 0.8;
        }
        let cmd = rig.accel_cmd(&a);
        for _ in 0..per_control {
            rig.step(Some(&cmd));
        }
        samples.push(rig.s.pos_w);
        worst = worst.max((rig.s.pos_w.z - 1.0).abs());
    }
    (samples, worst)
}

#[test]
fn noisy_hover_holds_height_within_a_few_cm() {
    let (_, worst) = noisy_hover(1000.0, 10.0, false);
    println!("max height error {worst:.4} m");
    assert!(worst < 0.05, "max height error {worst}");
}

#[test]
fn physics_at_400_hz_and_1_khz_agree() {
    let (a, _) = noisy_hover(1000.0, 5.0, true);
    let (b, _) = noisy_hover(400.0, 5.0, true);
    let worst = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).norm())
        .fold(0.0, f64::max);
    let travel = (a.last().unwrap() - a[0]).norm();
    println!("400 Hz vs 1 kHz: max position difference {worst:.4} m over {travel:.2} m");
    assert!(
        travel > 0.5,
        "the manoeuvre must move the vehicle: {travel}"
    );
    assert!(worst < 0.03, "max position difference {worst}");
}

#[test]
fn state_machine_flies_the_vehicle() {
    let mut rig = Rig::new(1000.0, 0.05, QuadState::at_rest(Vector3::zeros(), 0.2));
    let mut sm = FlightStateMachine::new(&rig.ap.params);
    let dt_c = 0.025;
    // `sensing(t)` says whether own measurements arrive; `on_cmd` issues commands.
    let run = |rig: &mut Rig, sm: &mut FlightStateMachine, secs: f64, sensing: bool| {
        for _ in 0..(secs / dt_c).round() as usize {
            let v_l = rig.vel_l();
            let z = rig.s.pos_w.z;
            let sp = sm.tick(rig.t, sensing, z, dt_c);
            let a = match sp {
                OuterSetpoint::MotorsOff => None,
                OuterSetpoint::Hold { z_d_m } => {
                    Some(hold_accel(&rig.ap.params, z_d_m, z, v_l.z, &v_l.xy()))
                }
                OuterSetpoint::Formation => {
                    Some(hold_accel(&rig.ap.params, 1.0, z, v_l.z, &v_l.xy()))
                }
                // Without sensing the caller only has its prediction; use truth here.
                OuterSetpoint::Descend { rate_mps } => {
                    Some(descend_accel(&rig.ap.params, rate_mps, v_l.z, &v_l.xy()))
                }
            };
            let cmd = a.map(|a| rig.accel_cmd(&a));
            for _ in 0..25 {
                rig.step(cmd.as_ref());
            }
        }
    };
    run(&mut rig, &mut sm, 1.0, true);
    assert_eq!(rig.s.pos_w.z, 0.0);
    sm.command(FlightCommand::Takeoff, rig.t);
    run(&mut rig, &mut sm, 6.0, true);
    assert_eq!(sm.mode(), FlightMode::Waiting);
    assert!((rig.s.pos_w.z - 1.0).abs() < 0.05, "z = {}", rig.s.pos_w.z);
    sm.command(FlightCommand::Operate, rig.t);
    assert_eq!(sm.mode(), FlightMode::Operating);
    run(&mut rig, &mut sm, 1.0, true);
    // Own sensing lost: emergency landing, then DOWN on the ground.
    run(&mut rig, &mut sm, 0.6, false);
    assert_eq!(sm.mode(), FlightMode::EmergencyLanding);
    let mut max_down_speed: f64 = 0.0;
    for _ in 0..200 {
        run(&mut rig, &mut sm, 0.025, false);
        max_down_speed = max_down_speed.max(-rig.s.vel_w.z);
    }
    assert_eq!(sm.mode(), FlightMode::Down);
    assert_eq!(rig.s.pos_w.z, 0.0);
    assert!(
        max_down_speed < 0.5,
        "emergency descent too fast: {max_down_speed}"
    );
    assert_eq!(
        sm.command(FlightCommand::Takeoff, rig.t),
        CommandOutcome::Refused
    );
    // Sensing back: take off again, then land.
    run(&mut rig, &mut sm, 0.1, true);
    assert!(matches!(
        sm.command(FlightCommand::Takeoff, rig.t),
        CommandOutcome::Accepted(_)
    ));
    run(&mut rig, &mut sm, 6.0, true);
    assert_eq!(sm.mode(), FlightMode::Waiting);
    sm.command(FlightCommand::Land, rig.t);
    run(&mut rig, &mut sm, 6.0, true);
    assert_eq!(sm.mode(), FlightMode::Down);
    assert_eq!(rig.s.pos_w.z, 0.0);
    assert!(rig.s.is_finite());
}
