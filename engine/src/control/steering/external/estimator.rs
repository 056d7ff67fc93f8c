//! The external system's estimate of the formation, thesis §5.2.2.2 Eqs 5.30–5.32 (L7621–L7870):
//! a constant-velocity KF on the centre position and velocity (5.30, 5.31; white-acceleration
//! process noise), and the formation x-axis heading ψ̂_f from 5.32: the formation executes
//! `v_Fh = R(ψ_f) u_vfh`, so `ψ_f = ∠v̂_Fh − ∠u_vfh` whenever both are large enough; that
//! measurement is low-pass filtered (5.32's "angular changes ... averaged through time") and,
//! between measurements, ψ̂_f is predicted with the issued angular command
//! (`rot_rate_scale · u_wfz`). The leader-follower variant reads the heading from the leader
//! instead ([`watched_heading`], MODEL §8).

use super::ExternalConfig;
use crate::estimation::kalman;
use crate::math::wrap_pi;
use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use rand::{Rng, RngExt};
use rand_distr::StandardNormal;

/// The formation heading ψ_f as a watcher of a leader-follower formation sees it: the direction
/// from the formation centre `centre_w` to the leader against the leader's desired offset
/// `leader_pos_f` in F. Not the leader's yaw: with aperture control (Eq 5.20) the front UAV turns
/// its sensor towards its neighbours, i.e. backwards. `fallback` (the yaw-based reading) when the
/// centre is unknown or the offset / separation is too short (< 0.3 m) to give a direction.
pub fn watched_heading(
    centre_w: Option<Vector2<f64>>,
    leader_w: Vector2<f64>,
    leader_pos_f: Vector2<f64>,
    fallback: f64,
) -> f64 {
    match centre_w {
        Some(c) if leader_pos_f.norm() > 0.3 && (leader_w - c).norm() > 0.3 => {
            let d = leader_w - c;
            wrap_pi(d.y.atan2(d.x) - leader_pos_f.y.atan2(leader_pos_f.x))
        }
        _ => fallback,
    }
}

/// The centre measurement as the scenario would generate it: truth plus isotropic Gaussian noise
/// of σ = `p.meas_sigma_m` from the passed rng (none drawn when σ = 0).
pub fn noisy_centre<R: Rng + ?Sized>(
    p: &ExternalConfig,
    truth_w: &Vector3<f64>,
    rng: &mut R,
) -> Vector3<f64> {
    if p.meas_sigma_m <= 0.0 {
        return *truth_w;
    }
    let n: [f64; 3] = std::array::from_fn(|_| rng.sample(StandardNormal));
    truth_w + Vector3::from(n) * p.meas_sigma_m
}

/// Pose estimator of the virtual structure: KF 5.30–5.31 on the centre and the 5.32 heading.
#[derive(Clone, Debug, PartialEq)]
pub struct FormationPoseEstimator {
    x: SVector<f64, 6>,
    p: SMatrix<f64, 6, 6>,
    initialised: bool,
    heading: f64,
    sigma: f64,
    q: f64,
    tau: f64,
    min_speed: f64,
}

impl FormationPoseEstimator {
    /// A fresh estimator (no centre yet; heading `ψ̂_f = initial_heading_deg`).
    pub fn new(p: &ExternalConfig) -> Self {
        Self {
            x: SVector::zeros(),
            p: SMatrix::identity(),
            initialised: false,
            heading: p.initial_heading_deg.to_radians(),
            sigma: p.kf_sigma_m.max(1e-4),
            q: p.kf_q_accel,
            tau: p.heading_tau_s.max(1e-3),
            min_speed: p.heading_min_speed_mps,
        }
    }

    /// 5.30: constant-velocity prediction over `dt` with white-acceleration noise, and ψ̂_f
    /// advanced by the issued angular rate.
    pub fn predict(&mut self, dt: f64, yaw_rate: f64) {
        self.heading = wrap_pi(self.heading + yaw_rate * dt);
        if !self.initialised || dt <= 0.0 {
            return;
        }
        let mut f = SMatrix::<f64, 6, 6>::identity();
        let mut q = SMatrix::<f64, 6, 6>::zeros();
        let (q11, q12, q22) = (
            self.q * dt * dt * dt / 3.0,
            self.q * dt * dt / 2.0,
            self.q * dt,
        );
        for a in 0..3 {
            f[(a, a + 3)] = dt;
            q[(a, a)] = q11;
            q[(a, a + 3)] = q12;
            q[(a + 3, a)] = q12;
            q[(a + 3, a + 3)] = q22;
        }
        kalman::predict(&mut self.x, &mut self.p, &f, &q);
    }

    /// 5.31: fuses a centre measurement (the first one initialises the filter at rest).
    pub fn update(&mut self, meas_w: &Vector3<f64>) {
        if !self.initialised {
            self.x = SVector::zeros();
            self.x.fixed_rows_mut::<3>(0).copy_from(meas_w);
            self.p = SMatrix::zeros();
            for a in 0..3 {
                self.p[(a, a)] = self.sigma * self.sigma;
                self.p[(a + 3, a + 3)] = 0.25;
            }
            self.initialised = true;
            return;
        }
        let mut h = SMatrix::<f64, 3, 6>::zeros();
        for a in 0..3 {
            h[(a, a)] = 1.0;
        }
        let r = SMatrix::<f64, 3, 3>::identity() * (self.sigma * self.sigma);
        kalman::update(&mut self.x, &mut self.p, &h, meas_w, &r, None);
    }

    /// 5.32 with the low-pass: when both the estimated horizontal velocity and the issued
    /// command `u_vfh` exceed the minimum speed, `ψ_f = ∠v̂_Fh − ∠u_vfh` pulls ψ̂_f with time
    /// constant τ. Returns whether a heading measurement was used.
    pub fn update_heading(&mut self, u_vfh: &Vector2<f64>, dt: f64) -> bool {
        let v = self.vel_w().xy();
        if !self.initialised || v.norm() < self.min_speed || u_vfh.norm() < self.min_speed {
            return false;
        }
        let meas = v.y.atan2(v.x) - u_vfh.y.atan2(u_vfh.x);
        let gain = (dt / self.tau).min(1.0);
        self.heading = wrap_pi(self.heading + gain * wrap_pi(meas - self.heading));
        true
    }

    /// Whether a centre measurement has arrived yet.
    pub fn initialised(&self) -> bool {
        self.initialised
    }

    /// Estimated centre x̂_F in W \[m\].
    pub fn pos_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    /// Estimated centre velocity v̂_F in W [m/s].
    pub fn vel_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// Estimated formation heading ψ̂_f \[rad\].
    pub fn heading(&self) -> f64 {
        self.heading
    }

    /// Overrides ψ̂_f (e.g. from a direct observation).
    pub fn set_heading(&mut self, psi: f64) {
        self.heading = wrap_pi(psi);
    }

    /// Position covariance trace \[m²\] (diagnostics).
    pub fn pos_var(&self) -> f64 {
        self.p[(0, 0)] + self.p[(1, 1)] + self.p[(2, 2)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::rot2;
    use crate::rng::ChaCha8Rng;
    use rand::SeedableRng;

    #[test]
    fn kf_converges_on_a_noisy_constant_velocity_centre() {
        // σ = 5 cm: the KF is told so, and its motion noise is lowered to suit a formation in
        // steady motion (the default q = 0.5 m²/s³ gives a 0.23 m/s RMS velocity error here).
        let p = ExternalConfig {
            kf_sigma_m: 0.05,
            meas_sigma_m: 0.05,
            kf_q_accel: 0.05,
            ..Default::default()
        };
        let mut est = FormationPoseEstimator::new(&p);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (v, dt) = (Vector3::new(0.5, -0.3, 0.0), 0.025);
        let mut x = Vector3::new(1.0, 2.0, 1.0);
        let (mut ss_pos, mut ss_vel, mut ss_meas) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..1600 {
            x += v * dt;
            est.predict(dt, 0.0);
            let m = noisy_centre(&p, &x, &mut rng);
            est.update(&m);
            if k >= 800 {
                ss_pos += (est.pos_w() - x).norm_squared();
                ss_vel += (est.vel_w() - v).norm_squared();
                ss_meas += (m - x).norm_squared();
            }
        }
        let (rp, rv, rm) = (
            (ss_pos / 800.0).sqrt(),
            (ss_vel / 800.0).sqrt(),
            (ss_meas / 800.0).sqrt(),
        );
        eprintln!(
            "KF, σ = 5 cm: last 20 s RMS |x̂ − x| = {rp:.3} m (raw {rm:.3}), |v̂ − v| = {rv:.3} m/s"
        );
        assert!(rp < 0.5 * rm && rv < 0.1, "{rp} {rv}");
    }

    #[test]
    fn heading_estimate_follows_a_turning_formation() {
        // The formation executes u = (0.6, 0) in its own frame while that frame turns at
        // 0.1 rad/s without any command (a slow distortion): the 5.32 estimate must follow with
        // a small lag (≈ rate · (τ + velocity lag)).
        let p = ExternalConfig::default();
        let mut est = FormationPoseEstimator::new(&p);
        let (dt, u) = (0.025, Vector2::new(0.6, 0.0));
        let (mut psi, mut c, mut v) = (0.5f64, Vector2::zeros(), Vector2::zeros());
        let mut worst = 0.0f64;
        for k in 0..2400 {
            psi += 0.1 * dt;
            v += (rot2(psi, &u) - v) * (dt / 0.5); // first-order velocity lag of the formation
            c += v * dt;
            est.predict(dt, 0.0);
            est.update(&Vector3::new(c.x, c.y, 1.0));
            est.update_heading(&u, dt);
            if k > 400 {
                worst = worst.max(wrap_pi(est.heading() - psi).abs());
            }
        }
        eprintln!(
            "heading follows a 0.1 rad/s turn within {:.2}°",
            worst.to_degrees()
        );
        assert!(worst < 12f64.to_radians(), "{}", worst.to_degrees());
        // A formation at rest gives no heading information: the estimate is kept.
        let h = est.heading();
        assert!(!est.update_heading(&Vector2::zeros(), dt));
        assert_eq!(est.heading(), h);
    }
}
