//! Propellers: thrust and drag torque per rotor (Eqs 3.1, 3.3), the body wrench with arm torques
//! derived as `r_m × F_m` (the printed Eq 3.4 is not copied, MODEL §1), and the held
//! multiplicative thrust noise of §6.2.1 (thesis L8219).
//!
//! Geometry (body x front, y left, z up): r1 = (l,0,0), r2 = (0,−l,0), r3 = (−l,0,0),
//! r4 = (0,l,0), every F_m = (0,0,F_m). Hence
//! `T_x = l (F4 − F2)` (as printed) and `T_y = l (F3 − F1)` (printed 3.4 has the opposite sign:
//! its frame differs). Front thrust gives T_y < 0, a negative rotation about +y, which lifts the
//! nose (a positive rotation about +y turns +x towards −z, nose down).
//! Yaw (Eq 3.3): `T_z = d (−ω1² + ω2² − ω3² + ω4²)`, i.e. rotors 1, 3 spin +z (counter-clockwise
//! seen from above; their drag reacts on the body along −z) and rotors 2, 4 spin −z.

use super::QuadrotorConfig;
use nalgebra::Vector3;
use rand_distr::{Distribution, StandardNormal};

/// Spin direction of each rotor along body +z (+1 counter-clockwise seen from above), Eq 3.3.
pub(crate) const SPIN: [f64; 4] = [1.0, -1.0, 1.0, -1.0];

/// Per-rotor thrusts `F_m = b ω_m² · factor_m` (Eq 3.1 with the noise factor) \[N\].
#[inline]
pub fn rotor_thrusts(p: &QuadrotorConfig, rotor_omega: &[f64; 4], factor: &[f64; 4]) -> [f64; 4] {
    let b = p.thrust_coeff;
    [
        b * rotor_omega[0] * rotor_omega[0] * factor[0],
        b * rotor_omega[1] * rotor_omega[1] * factor[1],
        b * rotor_omega[2] * rotor_omega[2] * factor[2],
        b * rotor_omega[3] * rotor_omega[3] * factor[3],
    ]
}

/// Total thrust \[N\] (Eq 3.1) and body torque [N·m] (`Σ r_m × F_m` and Eq 3.3) of the rotors.
/// The noise factor scales thrust only; the drag torque follows the rotor speed.
#[inline]
pub fn body_wrench(
    p: &QuadrotorConfig,
    rotor_omega: &[f64; 4],
    factor: &[f64; 4],
) -> (f64, Vector3<f64>) {
    let f = rotor_thrusts(p, rotor_omega, factor);
    let w2 = [
        rotor_omega[0] * rotor_omega[0],
        rotor_omega[1] * rotor_omega[1],
        rotor_omega[2] * rotor_omega[2],
        rotor_omega[3] * rotor_omega[3],
    ];
    let l = p.arm_m;
    let torque_b = Vector3::new(
        l * (f[3] - f[1]),
        l * (f[2] - f[0]),
        p.drag_coeff * (-w2[0] + w2[1] - w2[2] + w2[3]),
    );
    (f[0] + f[1] + f[2] + f[3], torque_b)
}

/// Held multiplicative thrust noise, MODEL §1: `factor_m = 1 + frac·N(0,1)`, redrawn at every
/// multiple of `hold_s` and held in between, so its effect does not depend on the physics rate
/// (as long as the step is shorter than the hold).
#[derive(Clone, Debug, PartialEq)]
pub struct PropellerNoise {
    frac: f64,
    hold_s: f64,
    /// Index of the hold period the current factors belong to (`i64::MIN` before the first draw).
    period: i64,
    /// [start, end) of that period [s]; a call inside it needs no division.
    period_start_s: f64,
    period_end_s: f64,
    factors: [f64; 4],
}

impl PropellerNoise {
    /// Noise of standard deviation `frac` (fraction of the thrust; thesis 0.05) held `hold_s` \[s\].
    pub fn new(frac: f64, hold_s: f64) -> Self {
        Self {
            frac,
            hold_s,
            period: i64::MIN,
            period_start_s: f64::INFINITY,
            period_end_s: f64::NEG_INFINITY,
            factors: [1.0; 4],
        }
    }

    /// The factors in force at time `t_s`; draws four new ones when `t_s` enters a new hold period.
    /// With `frac == 0` nothing is drawn and the factors are 1.
    #[inline]
    pub fn factors(&mut self, t_s: f64, rng: &mut impl rand::Rng) -> [f64; 4] {
        if self.frac == 0.0 {
            return [1.0; 4];
        }
        if t_s >= self.period_start_s && t_s < self.period_end_s {
            return self.factors;
        }
        // The small offset keeps t = k·hold (accumulated in floating point) in period k.
        let period = if self.hold_s > 0.0 {
            let k = (t_s / self.hold_s + 1e-9).floor();
            self.period_start_s = (k - 1e-9) * self.hold_s;
            self.period_end_s = (k + 1.0 - 1e-9) * self.hold_s;
            k as i64
        } else {
            // No hold: a new draw at every call.
            self.period.wrapping_add(1)
        };
        if period != self.period {
            self.period = period;
            for f in &mut self.factors {
                let n: f64 = StandardNormal.sample(rng);
                // A negative thrust would need > 20 σ at 5 %; clamp anyway.
                *f = (1.0 + self.frac * n).max(0.0);
            }
        }
        self.factors
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};

    #[test]
    fn arm_torques_follow_r_cross_f() {
        let p = QuadrotorConfig::default();
        let one = [1.0; 4];
        let r = p.rotor_positions_b();
        for m in 0..4 {
            let mut w = [0.0; 4];
            w[m] = 400.0;
            let (f, t) = body_wrench(&p, &w, &one);
            let fm = Vector3::new(0.0, 0.0, f);
            let expected = Vector3::new(r[m][0], r[m][1], r[m][2]).cross(&fm);
            assert!((t.xy() - expected.xy()).norm() < 1e-12, "rotor {m}");
            // Eq 3.3 sign pattern.
            assert_eq!(t.z.signum(), -SPIN[m]);
        }
        // Front rotor: torque about +y negative (nose up).
        let (_, t) = body_wrench(&p, &[400.0, 0.0, 0.0, 0.0], &one);
        assert!(t.y < 0.0);
    }

    #[test]
    fn noise_is_held_and_has_the_right_spread() {
        let mut rng = stream(1, 0, Purpose::ThrustNoise);
        let mut noise = PropellerNoise::new(0.05, 0.02);
        // Held within a period.
        let a = noise.factors(0.000, &mut rng);
        let b = noise.factors(0.019, &mut rng);
        let c = noise.factors(0.020, &mut rng);
        assert_eq!(a, b);
        assert_ne!(b, c);
        // Spread over many periods.
        let (mut s, mut s2, mut n) = (0.0, 0.0, 0.0);
        for k in 2..20_002 {
            for f in noise.factors(k as f64 * 0.02, &mut rng) {
                s += f - 1.0;
                s2 += (f - 1.0) * (f - 1.0);
                n += 1.0;
            }
        }
        let mean = s / n;
        let std = (s2 / n - mean * mean).sqrt();
        assert!(mean.abs() < 0.002, "mean {mean}");
        assert!((std - 0.05).abs() < 0.001, "std {std}");
    }

    #[test]
    fn noise_does_not_depend_on_the_physics_rate() {
        let sample = |dt: f64, t: f64| {
            let mut rng = stream(3, 2, Purpose::ThrustNoise);
            let mut noise = PropellerNoise::new(0.05, 0.02);
            let n = (t / dt).round() as usize;
            let mut last = [0.0; 4];
            for k in 0..=n {
                last = noise.factors(k as f64 * dt, &mut rng);
            }
            last
        };
        for t in [0.3, 0.75, 1.99] {
            assert_eq!(sample(0.001, t), sample(0.0025, t), "t = {t}");
        }
        let mut rng = stream(3, 2, Purpose::ThrustNoise);
        assert_eq!(
            PropellerNoise::new(0.0, 0.02).factors(0.0, &mut rng),
            [1.0; 4]
        );
    }
}
