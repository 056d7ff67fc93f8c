//! Self-state estimator, thesis §4.1 Eqs 4.2–4.3 (L3130–3240; MODEL §3): a Kalman filter on
//! `[z, v (3), f (3)]` in the flying frame L — height, velocity and a slowly varying
//! disturbance acceleration (random walk) — driven by the commanded collective thrust with the
//! measured φ, θ, and corrected by the height sensor and optic flow.
//!
//! Continuous model in L (Eq 3.6 with ψ removed): `ż = v_z`, `v̇ = a(u) + f + w_a − Ω × v`,
//! `ḟ = w_f − Ω × f`, with `a(u) = (T/m)·R(φ,θ) e_z − g e_z` and Ω = (0, 0, ψ̇). The frame L
//! turns with ψ̇, so a world-fixed vector (v, f) seen in L turns by −ψ̇ Δt per step; the thrust
//! acceleration is body-fixed and is applied at the step's mid-rotation.

use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use super::kalman;
use crate::issue::{Checks, ConfigIssue};
use crate::math::rot2;
use crate::sensors::self_sensors::SelfMeasurement;

/// Tuning of the self-state filter. Process noise is continuous white noise, so the values do
/// not depend on the filter rate.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SelfStateConfig {
    /// Amplitude spectral density of the unmodelled acceleration [m/s²/√Hz] (velocity random
    /// walk: the 1σ velocity drift after 1 s). \[chosen\] 0.15: covers the 5 % per-propeller
    /// thrust noise (≈ 0.04 equivalent), IMU attitude noise (≈ 0.015) and the lag between the
    /// commanded and the actual thrust and tilt, which dominates.
    /// Domain: (0, 100].
    pub accel_asd_mps2_per_rt_hz: f64,
    /// Random walk of the disturbance f [m/s² per √s] (1σ change of f over 1 s). \[chosen\] 0.05:
    /// wind and thrust-scale drift (battery sag) change over tens of seconds.
    /// Domain: [0, 100].
    pub dist_walk_mps2_per_rt_s: f64,
    /// Height-measurement std used by the filter \[m\]. \[thesis\] 0.07 (§6.2.1, L8227); keep equal
    /// to `SelfSensorConfig::height_std_m`.
    /// Domain: (0, 10] (the filter divides by it).
    pub height_meas_std_m: f64,
    /// Optic-flow std used by the filter [m/s]. \[thesis\] 0.20 (§6.2.1, L8229); keep equal to
    /// `SelfSensorConfig::flow_std_mps`.
    /// Domain: (0, 10].
    pub flow_meas_std_mps: f64,
    /// Initial height std \[m\]. \[chosen\] 0.1: the start height is known (on the ground).
    /// Domain: (0, 100].
    pub init_z_std_m: f64,
    /// Initial velocity std [m/s]. \[chosen\] 0.1: the vehicle starts at rest.
    /// Domain: (0, 100].
    pub init_vel_std_mps: f64,
    /// Initial disturbance std [m/s²]. \[chosen\] 0.5: wind / mass errors of a few tenths of g·5 %.
    /// Domain: (0, 100].
    pub init_dist_std_mps2: f64,
    /// Gravity [m/s²]; keep equal to the dynamics' value.
    /// Domain: (0, 100].
    pub gravity_mps2: f64,
}

impl Default for SelfStateConfig {
    fn default() -> Self {
        Self {
            accel_asd_mps2_per_rt_hz: 0.15,
            dist_walk_mps2_per_rt_s: 0.05,
            height_meas_std_m: 0.07,
            flow_meas_std_mps: 0.20,
            init_z_std_m: 0.1,
            init_vel_std_mps: 0.1,
            init_dist_std_mps2: 0.5,
            gravity_mps2: 9.81,
        }
    }
}

impl SelfStateConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `estimation.self_state`): each key's domain (its doc comment).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.positive(
            "accel_asd_mps2_per_rt_hz",
            self.accel_asd_mps2_per_rt_hz,
            100.0,
            "a spectral density",
        );
        c.within(
            "dist_walk_mps2_per_rt_s",
            self.dist_walk_mps2_per_rt_s,
            0.0,
            100.0,
            "a random walk",
        );
        c.positive(
            "height_meas_std_m",
            self.height_meas_std_m,
            10.0,
            "a σ in m",
        );
        c.positive(
            "flow_meas_std_mps",
            self.flow_meas_std_mps,
            10.0,
            "a σ in m/s",
        );
        c.positive("init_z_std_m", self.init_z_std_m, 100.0, "a σ in m");
        c.positive(
            "init_vel_std_mps",
            self.init_vel_std_mps,
            100.0,
            "a σ in m/s",
        );
        c.positive(
            "init_dist_std_mps2",
            self.init_dist_std_mps2,
            100.0,
            "a σ in m/s²",
        );
        c.positive(
            "gravity_mps2",
            self.gravity_mps2,
            100.0,
            "an acceleration in m/s²",
        );
        c.finish()
    }
}

/// Index of z in the state.
pub const IZ: usize = 0;
/// Index of v_x (v_y, v_z follow).
pub const IV: usize = 1;
/// Index of f_x (f_y, f_z follow).
pub const IF: usize = 4;

/// Specific-force acceleration in L from the collective thrust per mass and the tilt, with
/// `R = Rz(ψ) Ry(θ) Rx(φ)`: `R e_z` in L is `(cos φ sin θ, −sin φ, cos φ cos θ)` (Eq 3.6 /
/// inverse of Eq 4.1), minus gravity.
#[inline]
pub fn thrust_accel_l(thrust_per_mass: f64, phi: f64, theta: f64, g: f64) -> Vector3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    Vector3::new(
        thrust_per_mass * cp * st,
        -thrust_per_mass * sp,
        thrust_per_mass * cp * ct - g,
    )
}

/// Non-zero pattern of the Eq 4.2 transition `F = Rot(−Δψ)·A` on `[z, v (3), f (3)]`: row `i`
/// has entries in the columns `SELF_F_COLS[i][..SELF_F_LEN[i]]`, in increasing column order.
const SELF_F_COLS: [[usize; 4]; 7] = [
    [IZ, IV + 2, IF + 2, 0],
    [IV, IV + 1, IF, IF + 1],
    [IV, IV + 1, IF, IF + 1],
    [IV + 2, IF + 2, 0, 0],
    [IF, IF + 1, 0, 0],
    [IF, IF + 1, 0, 0],
    [IF + 2, 0, 0, 0],
];
const SELF_F_LEN: [usize; 7] = [3, 4, 4, 2, 2, 2, 1];

/// The non-zero entries of `F = Rot(−Δψ)·A` (A: Eq 4.2's integrator chains z ← v_z ← f_z and
/// v_h ← f_h; Rot: the x-y rotation of v and f with `c = cos(−Δψ)`, `s = sin(−Δψ)`), row by row
/// in the order of [`SELF_F_COLS`].
struct SelfF {
    v: [[f64; 4]; 7],
}

impl SelfF {
    /// Each entry is the value the dense product `Rot · A` gives: one non-zero product plus
    /// exact zeros. `x + 0.0` reproduces the dense sum's `+0` for an `s` of either zero sign.
    #[inline]
    fn new(dt: f64, c: f64, s: f64) -> Self {
        let dt2 = dt * dt;
        Self {
            v: [
                [1.0, dt, 0.5 * dt2, 0.0],
                [c, -s + 0.0, c * dt, -s * dt + 0.0],
                [s + 0.0, c, s * dt + 0.0, c * dt],
                [1.0, dt, 0.0, 0.0],
                [c, -s + 0.0, 0.0, 0.0],
                [s + 0.0, c, 0.0, 0.0],
                [1.0, 0.0, 0.0, 0.0],
            ],
        }
    }
}

/// `P ← F P Fᵀ + Q`, symmetrised: [`kalman::predict_cov`] with the products restricted to F's
/// non-zero entries (18 of 49), about a fifth of the flops of the two dense 7×7 products. Every
/// entry is the dense product's sum over k in the same increasing order with only the exact
/// `0·P` terms left out, so it has the dense product's value; only an entry that is exactly
/// zero can differ, in the sign of the zero (the z-chain/horizontal cross-covariances, zero by
/// structure, which only ever multiply into other zeros and are not output).
///
/// Q is passed as its non-zero entries `(row, column, value)` (17 of 49). The dense sum's
/// `acc + q` becomes `(acc + 0.0) + q` for those and `acc + 0.0` for the others: `acc + 0.0`
/// is `acc` except that it turns a −0 into +0, exactly as adding the dense Q's +0 did, and
/// then adding a `q` ≥ +0 gives `acc + q` again, so every entry keeps the dense bits.
#[inline]
fn predict_cov_sparse(p: &mut SMatrix<f64, 7, 7>, f: &SelfF, q: &[(usize, usize, f64)]) {
    // F P.
    let mut fp = SMatrix::<f64, 7, 7>::zeros();
    for i in 0..7 {
        let (cols, vals) = (&SELF_F_COLS[i], &f.v[i]);
        for j in 0..7 {
            let mut acc = vals[0] * p[(cols[0], j)];
            for m in 1..SELF_F_LEN[i] {
                acc += vals[m] * p[(cols[m], j)];
            }
            fp[(i, j)] = acc;
        }
    }
    // (F P) Fᵀ + Q.
    for j in 0..7 {
        let (cols, vals) = (&SELF_F_COLS[j], &f.v[j]);
        for i in 0..7 {
            let mut acc = fp[(i, cols[0])] * vals[0];
            for m in 1..SELF_F_LEN[j] {
                acc += fp[(i, cols[m])] * vals[m];
            }
            p[(i, j)] = acc + 0.0;
        }
    }
    for &(i, j, v) in q {
        p[(i, j)] += v;
    }
    kalman::symmetrize(p);
}

/// The Eqs 4.2–4.3 filter for one vehicle.
#[derive(Clone, Debug)]
pub struct SelfStateEstimator {
    x: SVector<f64, 7>,
    p: SMatrix<f64, 7, 7>,
    q_a: f64,
    q_f: f64,
    r_height: f64,
    r_flow: f64,
    g: f64,
    input_accel_l: Vector3<f64>,
    ego_accel_l: Vector3<f64>,
    since_height_s: f64,
    since_flow_s: f64,
}

impl SelfStateEstimator {
    /// A filter at rest at height `z0_m` with zero disturbance and the initial stds of `p`.
    pub fn new(p: &SelfStateConfig, z0_m: f64) -> Self {
        let mut x = SVector::<f64, 7>::zeros();
        x[IZ] = z0_m;
        let mut cov = SMatrix::<f64, 7, 7>::zeros();
        cov[(IZ, IZ)] = p.init_z_std_m.powi(2);
        for k in 0..3 {
            cov[(IV + k, IV + k)] = p.init_vel_std_mps.powi(2);
            cov[(IF + k, IF + k)] = p.init_dist_std_mps2.powi(2);
        }
        Self {
            x,
            p: cov,
            q_a: p.accel_asd_mps2_per_rt_hz.powi(2),
            q_f: p.dist_walk_mps2_per_rt_s.powi(2),
            r_height: p.height_meas_std_m.powi(2),
            r_flow: p.flow_meas_std_mps.powi(2),
            g: p.gravity_mps2,
            input_accel_l: Vector3::zeros(),
            ego_accel_l: Vector3::zeros(),
            since_height_s: 0.0,
            since_flow_s: 0.0,
        }
    }

    /// Eq 4.2 prediction over `dt` with the commanded thrust per mass [m/s²], the measured
    /// φ, θ \[rad\] and the gyro yaw rate [rad/s] held over the step.
    pub fn predict(&mut self, thrust_per_mass: f64, phi: f64, theta: f64, yaw_rate: f64, dt: f64) {
        let a_l = thrust_accel_l(thrust_per_mass, phi, theta, self.g);
        let f_l = self.dist_l();
        self.input_accel_l = a_l;
        self.ego_accel_l = a_l + f_l;
        let dpsi = yaw_rate * dt;
        // Body-fixed thrust acceleration seen in the step's start frame turns by +ψ̇s over the
        // step: its mean direction is at +Δψ/2.
        let a_h = rot2(0.5 * dpsi, &a_l.xy());
        let (dt2, dt3) = (dt * dt, dt * dt * dt);

        // Integrate in the start frame L0 (matrix A of Eq 4.2), then re-express v_h, f_h in
        // the end frame (rotation by −Δψ).
        let x = &mut self.x;
        x[IZ] += x[IV + 2] * dt + 0.5 * (a_l.z + x[IF + 2]) * dt2;
        let v_h = Vector2::new(
            x[IV] + (a_h.x + x[IF]) * dt,
            x[IV + 1] + (a_h.y + x[IF + 1]) * dt,
        );
        x[IV + 2] += (a_l.z + x[IF + 2]) * dt;
        let f_h = Vector2::new(x[IF], x[IF + 1]);
        let v_h = rot2(-dpsi, &v_h);
        let f_h = rot2(-dpsi, &f_h);
        x[IV] = v_h.x;
        x[IV + 1] = v_h.y;
        x[IF] = f_h.x;
        x[IF + 1] = f_h.y;

        // F = Rot(−Δψ)·A, kept as its non-zero entries (see `predict_cov_sparse`).
        let (s, c) = (-dpsi).sin_cos();
        let f = SelfF::new(dt, c, s);

        // Exact discretisation of the continuous white noises: w_a on v and w_f on f through
        // the integrator chains (z, v_z, f_z) and (v_h, f_h). Q is isotropic in x-y, so the
        // rotation leaves it unchanged.
        let (qa, qf) = (self.q_a, self.q_f);
        let dt4 = dt2 * dt2;
        let dt5 = dt4 * dt;
        let (h_vv, h_vf, h_ff) = (qa * dt + qf * dt3 / 3.0, qf * dt2 / 2.0, qf * dt);
        let (z, vz, fz) = (IZ, IV + 2, IF + 2);
        let (q_zz, q_zv, q_zf) = (
            qa * dt3 / 3.0 + qf * dt5 / 20.0,
            qa * dt2 / 2.0 + qf * dt4 / 8.0,
            qf * dt3 / 6.0,
        );
        let (q_vv, q_vf, q_ff) = (qa * dt + qf * dt3 / 3.0, qf * dt2 / 2.0, qf * dt);
        // The non-zero entries of Q (see `predict_cov_sparse`).
        let q = [
            (IV, IV, h_vv),
            (IV, IF, h_vf),
            (IF, IV, h_vf),
            (IF, IF, h_ff),
            (IV + 1, IV + 1, h_vv),
            (IV + 1, IF + 1, h_vf),
            (IF + 1, IV + 1, h_vf),
            (IF + 1, IF + 1, h_ff),
            (z, z, q_zz),
            (z, vz, q_zv),
            (z, fz, q_zf),
            (vz, vz, q_vv),
            (vz, fz, q_vf),
            (fz, fz, q_ff),
            (vz, z, q_zv),
            (fz, z, q_zf),
            (fz, vz, q_vf),
        ];

        predict_cov_sparse(&mut self.p, &f, &q);
        self.since_height_s += dt;
        self.since_flow_s += dt;
    }

    /// Eq 4.3 update with whatever the sample holds (height and/or optic flow). The flow axes
    /// are independent (diagonal R), so they are fused as two scalar updates.
    pub fn update(&mut self, m: &SelfMeasurement) {
        if let Some(h) = m.height_m {
            let innov = h - self.x[IZ];
            if kalman::update_component(&mut self.x, &mut self.p, IZ, innov, self.r_height, None)
                .applied()
            {
                self.since_height_s = 0.0;
            }
        }
        if let Some(v) = m.vel_h_l {
            let mut ok = false;
            for k in 0..2 {
                let innov = v[k] - self.x[IV + k];
                ok |= kalman::update_component(
                    &mut self.x,
                    &mut self.p,
                    IV + k,
                    innov,
                    self.r_flow,
                    None,
                )
                .applied();
            }
            if ok {
                self.since_flow_s = 0.0;
            }
        }
    }

    /// Estimated height \[m\].
    #[inline]
    pub fn z(&self) -> f64 {
        self.x[IZ]
    }

    /// Estimated velocity in L [m/s].
    #[inline]
    pub fn vel_l(&self) -> Vector3<f64> {
        Vector3::new(self.x[IV], self.x[IV + 1], self.x[IV + 2])
    }

    /// Estimated disturbance acceleration in L [m/s²] (Eq 4.1 subtracts it from the command).
    #[inline]
    pub fn dist_l(&self) -> Vector3<f64> {
        Vector3::new(self.x[IF], self.x[IF + 1], self.x[IF + 2])
    }

    /// Own acceleration over the last predicted step, `a(u) + f̂`, in L at the start of that
    /// step [m/s²]: the ego-motion input `a_i` of the neighbour tracker (Eq 4.4, MODEL §4).
    /// Call the tracker's predict with the same `dt` and yaw rate.
    #[inline]
    pub fn ego_accel_l(&self) -> Vector3<f64> {
        self.ego_accel_l
    }

    /// The thrust-only part `a(u)` of the last prediction (without f̂) [m/s²].
    #[inline]
    pub fn input_accel_l(&self) -> Vector3<f64> {
        self.input_accel_l
    }

    /// Time since the last fused height measurement \[s\] (safety trigger 2, MODEL §2).
    #[inline]
    pub fn time_since_height_s(&self) -> f64 {
        self.since_height_s
    }

    /// Time since the last fused optic-flow measurement \[s\].
    #[inline]
    pub fn time_since_flow_s(&self) -> f64 {
        self.since_flow_s
    }

    /// State covariance.
    #[inline]
    pub fn covariance(&self) -> &SMatrix<f64, 7, 7> {
        &self.p
    }

    /// State `[z, v_l (3), f_l (3)]`.
    #[inline]
    pub fn state(&self) -> &SVector<f64, 7> {
        &self.x
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{flying_to_world, world_to_flying};
    use crate::rng::{Purpose, stream};
    use crate::sensors::self_sensors::{SelfSensorConfig, measure_self};
    use nalgebra::UnitQuaternion;
    use rand::RngExt;
    use rand_distr::StandardNormal;

    const G: f64 = 9.81;

    /// Tilt and thrust that realise the specific force `u_l` (incl. gravity) in L.
    fn attitude_for(u_l: &Vector3<f64>) -> (f64, f64, f64) {
        let t = u_l.norm();
        ((-u_l.y / t).asin(), u_l.x.atan2(u_l.z), t)
    }

    #[test]
    fn thrust_direction_matches_rotation() {
        let (phi, theta) = (0.2, -0.3);
        let q = UnitQuaternion::from_euler_angles(phi, theta, 0.0);
        let a = thrust_accel_l(2.0, phi, theta, G);
        assert!((q * Vector3::z() * 2.0 - Vector3::new(0.0, 0.0, G) - a).norm() < 1e-12);
        let (p2, t2, tm) = attitude_for(&(a + Vector3::new(0.0, 0.0, G)));
        assert!((p2 - phi).abs() < 1e-12 && (t2 - theta).abs() < 1e-12 && (tm - 2.0).abs() < 1e-12);
    }

    /// Realistic run: world-frame truth at 1 kHz, a constant world disturbance, yawing,
    /// noisy IMU/gyro/height/flow at 40 Hz.
    #[test]
    fn self_kf_tracks_yawing_vehicle_with_disturbance() {
        let sp = SelfSensorConfig::default();
        let mut est = SelfStateEstimator::new(&SelfStateConfig::default(), 1.0);
        let mut rng = stream(11, 0, Purpose::SelfSensors);
        let mut nrng = stream(11, 0, Purpose::ThrustNoise);
        let (dt, sub) = (0.025, 25);
        let h = dt / sub as f64;
        let f_w = Vector3::new(0.3, -0.2, 0.15);
        let (mut pos, mut vel, mut psi) = (Vector3::new(0.0, 0.0, 1.0), Vector3::zeros(), 0.0);
        let (mut sv, mut sz, mut sf, mut n, mut nf) = (0.0, 0.0, 0.0, 0usize, 0usize);
        let steps = 4800; // 120 s
        for k in 0..steps {
            let t = k as f64 * dt;
            let psi_dot = 0.4 + 0.3 * (0.3 * t).sin();
            let vel_l = world_to_flying(psi, &vel);
            // Smooth manoeuvre plus damping so the truth stays bounded (uses truth; this is a
            // test of the estimator, not of a controller).
            let a_des = Vector3::new(
                0.8 * (0.5 * t).sin() - 0.5 * vel_l.x,
                0.6 * (0.37 * t).cos() - 0.5 * vel_l.y,
                0.3 * (0.8 * t).sin() - (pos.z - 1.0) - vel.z,
            );
            let (phi, theta, tpm) = attitude_for(&(a_des + Vector3::new(0.0, 0.0, G)));
            let q = UnitQuaternion::from_euler_angles(phi, theta, psi);
            let omega_b = Vector3::new(
                -theta.sin() * psi_dot,
                phi.sin() * theta.cos() * psi_dot,
                phi.cos() * theta.cos() * psi_dot,
            );
            let m = measure_self(&sp, &pos, &vel, &q, &omega_b, t, &mut rng);
            est.update(&m);
            if t > 20.0 {
                let ve = est.vel_l() - world_to_flying(psi, &vel);
                sv += ve.xy().norm_squared();
                sz += (est.z() - pos.z).powi(2);
                n += 1;
            }
            if t > 100.0 {
                sf += (est.dist_l() - world_to_flying(psi, &f_w)).norm();
                nf += 1;
            }
            let u_l = thrust_accel_l(tpm, phi, theta, G);
            for _ in 0..sub {
                psi += psi_dot * h;
                let noise: Vector3<f64> = Vector3::from_fn(|_, _| nrng.sample(StandardNormal));
                let acc = flying_to_world(psi, &u_l) + f_w + 0.2 * noise;
                vel += acc * h;
                pos += vel * h;
            }
            est.predict(tpm, m.phi, m.theta, m.yaw_rate, dt);
        }
        let (rv, rz, mf) = (
            (sv / n as f64).sqrt(),
            (sz / n as f64).sqrt(),
            sf / nf as f64,
        );
        println!("self KF: v_h RMS {rv:.4} m/s, z RMS {rz:.4} m, |f err| mean {mf:.4} m/s²");
        assert!(rv < 0.10, "horizontal velocity RMS {rv}");
        assert!(rz < 0.05, "height RMS {rz}");
        assert!(mf < 0.08, "disturbance error {mf}");
    }

    /// NEES consistency: truth follows the filter's own continuous model (white acceleration,
    /// random-walk disturbance, rotating frame) simulated with fine sub-steps; Monte Carlo
    /// over M runs of K ≥ 2000 steps. Per step, M·ε̄_k ~ χ²(7M).
    #[test]
    fn self_kf_nees_is_consistent() {
        let p = SelfStateConfig::default();
        let (m_runs, k_steps, dt, sub) = (40usize, 2000usize, 0.025, 10usize);
        let h = dt / sub as f64;
        let (qa, qf) = (
            p.accel_asd_mps2_per_rt_hz.powi(2),
            p.dist_walk_mps2_per_rt_s.powi(2),
        );
        let mut nees_sum = vec![0.0; k_steps];
        let mut nees_v_total = 0.0;
        for run in 0..m_runs {
            let mut rng = stream(100 + run as u64, 0, Purpose::SelfSensors);
            let mut n = || -> f64 { rng.sample(StandardNormal) };
            let mut est = SelfStateEstimator::new(&p, 1.0);
            // Truth drawn from the prior.
            let chol = est.covariance().cholesky().unwrap();
            let w = SVector::<f64, 7>::from_fn(|_, _| n());
            let mut x = est.state() + chol.l() * w;
            for k in 0..k_steps {
                let t = k as f64 * dt;
                let meas = SelfMeasurement {
                    height_m: Some(x[IZ] + p.height_meas_std_m * n()),
                    vel_h_l: Some(Vector2::new(
                        x[IV] + p.flow_meas_std_mps * n(),
                        x[IV + 1] + p.flow_meas_std_mps * n(),
                    )),
                    phi: 0.0,
                    theta: 0.0,
                    yaw_rate: 0.0,
                };
                est.update(&meas);
                let e = est.state() - x;
                let nees = kalman::nees(&e, est.covariance()).unwrap();
                nees_sum[k] += nees;
                let ev = Vector3::new(e[IV], e[IV + 1], e[IV + 2]);
                let pv = est.covariance().fixed_view::<3, 3>(IV, IV).into_owned();
                nees_v_total += kalman::nees(&ev, &pv).unwrap();
                // Input and yaw rate for the coming step.
                let (phi, theta) = (0.1 * (0.7 * t).sin(), 0.1 * (0.43 * t).cos());
                let tpm = G + 0.5 * (0.9 * t).sin();
                let psi_dot = 0.5 + 0.4 * (0.2 * t).sin();
                let a_l = thrust_accel_l(tpm, phi, theta, G);
                // Sub-stepped truth in the world-fixed frame aligned with L at the step start.
                for s in 0..sub {
                    let alpha = psi_dot * (s as f64 + 0.5) * h;
                    let a_h = rot2(alpha, &a_l.xy());
                    let acc = Vector3::new(a_h.x, a_h.y, a_l.z);
                    let sa = (qa / h).sqrt();
                    let sf = (qf * h).sqrt();
                    let wa = Vector3::new(sa * n(), sa * n(), sa * n());
                    let dv = (acc + Vector3::new(x[IF], x[IF + 1], x[IF + 2]) + wa) * h;
                    x[IZ] += x[IV + 2] * h + 0.5 * dv.z * h;
                    for i in 0..3 {
                        x[IV + i] += dv[i];
                        x[IF + i] += sf * n();
                    }
                }
                let dpsi = psi_dot * dt;
                let v_h = rot2(-dpsi, &Vector2::new(x[IV], x[IV + 1]));
                let f_h = rot2(-dpsi, &Vector2::new(x[IF], x[IF + 1]));
                (x[IV], x[IV + 1], x[IF], x[IF + 1]) = (v_h.x, v_h.y, f_h.x, f_h.y);
                est.predict(tpm, phi, theta, psi_dot, dt);
            }
        }
        let m = m_runs as f64;
        let (lo, hi) = (
            kalman::chi2_quantile_wh(7.0 * m, -1.959964) / m,
            kalman::chi2_quantile_wh(7.0 * m, 1.959964) / m,
        );
        let inside = nees_sum
            .iter()
            .filter(|s| (lo..=hi).contains(&(*s / m)))
            .count() as f64
            / k_steps as f64;
        let avg = nees_sum.iter().sum::<f64>() / (m * k_steps as f64);
        let avg_v = nees_v_total / (m * k_steps as f64);
        // The grand average: K·M samples, but time-correlated; require it inside the per-step
        // bounds of the M-run average (the standard Monte Carlo test) and near the dof.
        println!(
            "self KF NEES: mean {avg:.3} (dof 7), velocity NEES {avg_v:.3} (dof 3), \
             per-step 95% bounds [{lo:.3}, {hi:.3}], fraction inside {inside:.3}"
        );
        assert!(
            (lo..=hi).contains(&avg),
            "mean NEES {avg} outside [{lo}, {hi}]"
        );
        assert!(
            inside > 0.90,
            "only {inside} of the steps inside the 95 % bounds"
        );
        assert!((avg_v - 3.0).abs() < 0.3, "velocity NEES {avg_v}");
    }
}
