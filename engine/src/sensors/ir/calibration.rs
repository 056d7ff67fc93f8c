//! Calibration of the IR receivers and beacons, thesis §5.1.2.4 Algorithm 1 (L5943–6332,
//! Eqs 5.16–5.17; results §7.1.2.1, Fig 7.7); MODEL §6.
//!
//! Per receiver, from data pairs (beacon position in B_i, RSS) of one reference beacon with
//! C = 1, alternate:
//! - `optimize_g` — g's parameters by linear least squares: with the knots fixed, g is linear
//!   in `(g(0), s_0 … s_K)` (rss.rs), so Eq 5.16 over g is a polynomial LSQ;
//! - `optimize_f` — f's α, β by damped Gauss–Newton (Eq 5.16 over f, g held);
//! - `optimize_r` — the receiver heading (azimuth, elevation) by damped Gauss–Newton (Eq 5.17),
//!   f and g held.
//!
//! Receiver and beacon positions are not optimised (the thesis: small position errors only
//! produce small errors, §5.1.2.4, L6290). C_b of the other beacons comes from RSS taken at one
//! fixed relative position in front of a reference receiver, compared with the reference beacon's
//! (`beacon_gain`). Dynamic matrices are fine here: calibration is not part of the step.

use super::geometry::{az_el, heading};
use super::rss::{Absorption, RssModel};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2, Vector3};

/// One calibration data pair: where the reference beacon was (B_i) and what the receiver read.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DataPair {
    /// Reference-beacon position in the body frame of the calibrated system \[m\].
    pub beacon_pos_b: Vector3<f64>,
    /// Measured RSS.
    pub rss: f64,
}

/// The result of calibrating one receiver.
#[derive(Clone, Debug, PartialEq)]
pub struct ReceiverCalibration {
    /// Calibrated f and g.
    pub model: RssModel,
    /// Calibrated heading (unit).
    pub heading_b: Vector3<f64>,
    /// RMS of `RSS − g(E)` over the data with the initial parameters.
    pub rms_before: f64,
    /// Same with the calibrated parameters.
    pub rms_after: f64,
}

/// Iteration counts of Algorithm 1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CalibrationParams {
    /// Outer iterations (f/g step, then heading step).
    pub outer: usize,
    /// Inner iterations of optimize_g / optimize_f per outer iteration.
    pub inner: usize,
}

impl Default for CalibrationParams {
    /// \[chosen\] 30 × 5: converges on the test data well before.
    fn default() -> Self {
        Self {
            outer: 30,
            inner: 5,
        }
    }
}

#[inline]
fn incidence(h: &Vector3<f64>, pos: &Vector3<f64>, pb: &Vector3<f64>) -> (f64, f64) {
    let d = pb - pos;
    let d2 = d.norm_squared();
    (h.dot(&d) / d2.sqrt(), d2)
}

/// RMS of `RSS − g(C f(cos θ)/d²)` over `pairs` (C = 1, the reference beacon).
pub fn rms_error(pairs: &[DataPair], pos: &Vector3<f64>, h: &Vector3<f64>, m: &RssModel) -> f64 {
    let s: f64 = pairs
        .iter()
        .map(|p| {
            let (c, d2) = incidence(h, pos, &p.beacon_pos_b);
            (p.rss - m.rss(1.0, c, d2)).powi(2)
        })
        .sum();
    (s / pairs.len().max(1) as f64).sqrt()
}

/// optimize_g: linear least squares for g's parameters with f and the heading held.
fn optimize_g(pairs: &[DataPair], pos: &Vector3<f64>, h: &Vector3<f64>, m: &mut RssModel) {
    let np = m.g.n_segments() + 1;
    let mut a = DMatrix::<f64>::zeros(pairs.len(), np);
    let mut b = DVector::<f64>::zeros(pairs.len());
    let mut w = vec![0.0; np];
    for (l, p) in pairs.iter().enumerate() {
        let (c, d2) = incidence(h, pos, &p.beacon_pos_b);
        m.g.basis(m.energy(1.0, c, d2), &mut w);
        // Relative weighting: the noise is 2 % of the RSS, so residuals count relative to it.
        let wt = 1.0 / p.rss.max(1.0);
        for k in 0..np {
            a[(l, k)] = w[k] * wt;
        }
        b[l] = p.rss * wt;
    }
    // A small ridge keeps knots without data (slopes nobody constrains) at their old values.
    let cur: DVector<f64> = DVector::from_iterator(
        np,
        std::iter::once(m.g.offset()).chain(m.g.slopes().iter().copied()),
    );
    let lambda = 1e-9 * (a.transpose() * &a).trace().max(1e-12);
    let ata = a.transpose() * &a + DMatrix::identity(np, np) * lambda;
    let atb = a.transpose() * b + &cur * lambda;
    if let Some(ch) = ata.cholesky() {
        let p = ch.solve(&atb);
        let min_slope = 1e-3 * m.g.slopes().iter().cloned().fold(0.0, f64::max);
        m.g = m.g.with_params(p.as_slice(), min_slope);
    }
}

/// Damped Gauss–Newton for two parameters: `resid_jac(θ)` returns Σ rᵀr, JᵀJ, Jᵀr.
fn gauss_newton2(
    theta: &mut Vector2<f64>,
    iters: usize,
    mut resid_jac: impl FnMut(&Vector2<f64>) -> (f64, Matrix2<f64>, Vector2<f64>),
) {
    let mut mu = 1e-3;
    for _ in 0..iters {
        let (cost, jtj, jtr) = resid_jac(theta);
        let mut improved = false;
        for _ in 0..10 {
            let damped = jtj + Matrix2::from_diagonal(&jtj.diagonal()) * mu;
            let Some(step) = damped.try_inverse().map(|inv| inv * jtr) else {
                break;
            };
            let cand = *theta - step;
            let (c2, _, _) = resid_jac(&cand);
            if c2 < cost {
                *theta = cand;
                mu = (mu * 0.3).max(1e-9);
                improved = true;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
}

/// optimize_f: α, β with g and the heading held.
fn optimize_f(
    pairs: &[DataPair],
    pos: &Vector3<f64>,
    h: &Vector3<f64>,
    m: &mut RssModel,
    iters: usize,
) {
    let g = m.g;
    let mut th = Vector2::new(m.f.alpha, m.f.beta);
    gauss_newton2(&mut th, iters, |t| {
        let f = Absorption {
            alpha: t.x,
            beta: t.y,
        };
        let (mut cost, mut jtj, mut jtr) = (0.0, Matrix2::zeros(), Vector2::zeros());
        for p in pairs {
            let (c, d2) = incidence(h, pos, &p.beacon_pos_b);
            let e = f.f(c) / d2;
            let (gv, dg) = g.g_dg(e);
            let wt = 1.0 / p.rss.max(1.0);
            let r = (gv - p.rss) * wt;
            let cp = c.max(0.0);
            let j = Vector2::new(dg * cp / d2, dg * cp.sqrt() / d2) * wt;
            cost += r * r;
            jtj += j * j.transpose();
            jtr += j * r;
        }
        (cost, jtj, jtr)
    });
    m.f = Absorption {
        alpha: th.x,
        beta: th.y,
    };
}

/// optimize_r: the heading's (azimuth, elevation) with f and g held (Eq 5.17).
fn optimize_r(
    pairs: &[DataPair],
    pos: &Vector3<f64>,
    h: &mut Vector3<f64>,
    m: &RssModel,
    iters: usize,
) {
    let (az, el) = az_el(h);
    let mut th = Vector2::new(az, el);
    gauss_newton2(&mut th, iters, |t| {
        let hh = heading(t.x, t.y);
        let (sa, ca) = t.x.sin_cos();
        let (se, ce) = t.y.sin_cos();
        let dh_da = Vector3::new(-ce * sa, ce * ca, 0.0);
        let dh_de = Vector3::new(-se * ca, -se * sa, ce);
        let (mut cost, mut jtj, mut jtr) = (0.0, Matrix2::zeros(), Vector2::zeros());
        for p in pairs {
            let d = p.beacon_pos_b - pos;
            let d2 = d.norm_squared();
            let u = d / d2.sqrt();
            let c = hh.dot(&u);
            let e = m.f.f(c) / d2;
            let (gv, dg) = m.g.g_dg(e);
            let wt = 1.0 / p.rss.max(1.0);
            let r = (gv - p.rss) * wt;
            let k = if c > 0.0 {
                dg * m.f.df(c) / d2 * wt
            } else {
                0.0
            };
            let j = Vector2::new(k * dh_da.dot(&u), k * dh_de.dot(&u));
            cost += r * r;
            jtj += j * j.transpose();
            jtr += j * r;
        }
        (cost, jtj, jtr)
    });
    *h = heading(th.x, th.y);
}

/// Algorithm 1 for one receiver at `pos_b`, starting from `heading0` and `model0`.
pub fn calibrate_receiver(
    pairs: &[DataPair],
    pos_b: &Vector3<f64>,
    heading0: &Vector3<f64>,
    model0: &RssModel,
    p: &CalibrationParams,
) -> ReceiverCalibration {
    let mut m = *model0;
    let mut h = heading0.normalize();
    let rms_before = rms_error(pairs, pos_b, &h, &m);
    for _ in 0..p.outer {
        for _ in 0..p.inner {
            optimize_g(pairs, pos_b, &h, &mut m);
            optimize_f(pairs, pos_b, &h, &mut m, 3);
        }
        optimize_r(pairs, pos_b, &mut h, &m, 5);
    }
    ReceiverCalibration {
        rms_after: rms_error(pairs, pos_b, &h, &m),
        model: m,
        heading_b: h,
        rms_before,
    }
}

/// C_b of a beacon from RSS taken at one fixed relative position in front of a reference
/// receiver, compared with the reference beacon's RSS there (C_ref = 1): `E_b / E_ref` through
/// `g⁻¹`, averaged over the repetitions.
pub fn beacon_gain(rss_beacon: &[f64], rss_reference: &[f64], g: &super::rss::GainCurve) -> f64 {
    let mean = |v: &[f64]| v.iter().map(|&r| g.inverse(r)).sum::<f64>() / v.len().max(1) as f64;
    mean(rss_beacon) / mean(rss_reference).max(1e-12)
}

/// Data pairs of the reference beacon around a receiver whose true heading is `h_true`, as a
/// calibration rig (§7.1.2.1, L9173–9181) would take them: ranges 0.8–3 m, directions within 70°
/// of the design heading `h_design` (the rig is set up from the design), RSS with 2 % noise
/// \[chosen\], kept above the threshold (200); 400 pairs from the `seed`'s relative-sensor
/// stream of vehicle 0.
pub fn rig_pairs(
    seed: u64,
    pos: &Vector3<f64>,
    h_design: &Vector3<f64>,
    h_true: &Vector3<f64>,
    m: &RssModel,
) -> Vec<DataPair> {
    use crate::rng::{Purpose, stream};
    use rand::RngExt;
    use rand_distr::StandardNormal;
    let mut rng = stream(seed, 0, Purpose::RelativeSensor);
    let (az0, el0) = az_el(h_design);
    let mut out = Vec::new();
    while out.len() < 400 {
        let r: f64 = rng.random_range(0.8..3.0);
        let da: f64 = rng.random_range(-70f64..70.0).to_radians();
        let de: f64 = rng.random_range(-70f64..70.0).to_radians();
        let u = heading(az0 + da, (el0 + de).clamp(-1.5, 1.5));
        if u.dot(h_design) < 70f64.to_radians().cos() {
            continue;
        }
        let pb = pos + u * r;
        let (c, d2) = incidence(h_true, pos, &pb);
        let rss = m.rss(1.0, c, d2) * (1.0 + 0.02 * rng.sample::<f64, _>(StandardNormal));
        if c > 0.0 && rss >= 200.0 {
            out.push(DataPair {
                beacon_pos_b: pb,
                rss,
            });
        }
    }
    out
}

/// The §7.1.2.1 experiment (Fig 7.7, L9190–9200): the design's top receiver of section 0° (45°
/// up) actually mounted at `true_el_deg`, calibrated by Algorithm 1 from [`rig_pairs`] of
/// `seed`, starting from the design heading and generic f, g. Returns (calibrated elevation
/// \[deg\], RMS RSS error before, after).
pub fn mis_mounted_receiver(seed: u64, true_el_deg: f64) -> (f64, f64, f64) {
    use super::geometry::{GeometryConfig, IrGeometry};
    use super::rss::{Absorption, GainCurve};
    let truth = RssModel::default();
    let design = IrGeometry::design(&GeometryConfig::default(), 0.17, &truth);
    let rx = &design.receivers[1];
    let (az, _) = az_el(&rx.heading_b);
    let h_true = heading(az, true_el_deg.to_radians());
    let data = rig_pairs(seed, &rx.pos_b, &rx.heading_b, &h_true, &truth);
    let Ok(g) = GainCurve::new(
        0.0,
        truth.g.knots(),
        &[4000.0, 4000.0, 1500.0, 800.0, 100.0],
    ) else {
        return (f64::NAN, f64::NAN, f64::NAN);
    };
    let init = RssModel {
        f: Absorption {
            alpha: 1.0,
            beta: 0.0,
        },
        g,
    };
    let cal = calibrate_receiver(
        &data,
        &rx.pos_b,
        &rx.heading_b,
        &init,
        &CalibrationParams::default(),
    );
    let (_, el) = az_el(&cal.heading_b);
    (el.to_degrees(), cal.rms_before, cal.rms_after)
}

#[cfg(test)]
mod tests {
    use super::super::geometry::{GeometryConfig, IrGeometry};
    use super::super::rss::GainCurve;
    use super::*;
    use crate::rng::{Purpose, stream};
    use rand::RngExt;
    use rand_distr::StandardNormal;

    fn pairs(
        pos: &Vector3<f64>,
        h_design: &Vector3<f64>,
        h_true: &Vector3<f64>,
        m: &RssModel,
    ) -> Vec<DataPair> {
        rig_pairs(3, pos, h_design, h_true, m)
    }

    #[test]
    fn calibration_recovers_a_receiver_mounted_at_55_instead_of_45_degrees() {
        let design = IrGeometry::design(&GeometryConfig::default(), 0.17, &RssModel::default());
        let rx = &design.receivers[1]; // top station, section 0°, 45° up
        let (az, el) = az_el(&rx.heading_b);
        assert!((el.to_degrees() - 45.0).abs() < 1e-9);
        let h_true = heading(az, 55f64.to_radians());
        let truth = RssModel::default();
        let data = pairs(&rx.pos_b, &rx.heading_b, &h_true, &truth);
        // Start from the design heading and generic f, g (as Algorithm 1's initial values).
        let init = RssModel {
            f: Absorption {
                alpha: 1.0,
                beta: 0.0,
            },
            g: GainCurve::new(
                0.0,
                truth.g.knots(),
                &[4000.0, 4000.0, 1500.0, 800.0, 100.0],
            )
            .unwrap(),
        };
        let cal = calibrate_receiver(
            &data,
            &rx.pos_b,
            &rx.heading_b,
            &init,
            &CalibrationParams::default(),
        );
        let (_, el_cal) = az_el(&cal.heading_b);
        // The public experiment the thesis comparison runs is this one, draw for draw.
        assert_eq!(mis_mounted_receiver(3, 55.0).0, el_cal.to_degrees());
        // The same data with the true heading and the design's (= true) f, g: the noise floor.
        let floor = rms_error(&data, &rx.pos_b, &h_true, &truth);
        println!(
            "calibration: elevation 45° (design) → {:.2}° (true 55°); RMS RSS error {:.1} → {:.1} \
             (noise floor {:.1}); f = {:.3} c + {:.3} √c",
            el_cal.to_degrees(),
            cal.rms_before,
            cal.rms_after,
            floor,
            cal.model.f.alpha,
            cal.model.f.beta
        );
        assert!(
            (el_cal.to_degrees() - 55.0).abs() < 5.0,
            "elevation {:.2}°",
            el_cal.to_degrees()
        );
        assert!(
            cal.rms_after < 0.5 * cal.rms_before,
            "{} → {}",
            cal.rms_before,
            cal.rms_after
        );
        assert!(
            cal.rms_after < 1.5 * floor,
            "after {} vs floor {floor}",
            cal.rms_after
        );
        // The design heading with the true f, g still leaves a large error: the heading matters.
        let design_only = rms_error(&data, &rx.pos_b, &rx.heading_b, &truth);
        assert!(
            design_only > 2.0 * cal.rms_after,
            "{design_only} vs {}",
            cal.rms_after
        );
    }

    #[test]
    fn beacon_gain_by_comparison_with_the_reference_beacon() {
        let m = RssModel::default();
        let mut rng = stream(4, 0, Purpose::RelativeSensor);
        // 2.5 m: in g's high-gain, nearly linear part, where 2 % RSS noise is 2 % energy noise.
        let d2 = 2.5f64 * 2.5;
        let mut read = |c_b: f64| -> Vec<f64> {
            (0..100)
                .map(|_| m.rss(c_b, 1.0, d2) * (1.0 + 0.02 * rng.sample::<f64, _>(StandardNormal)))
                .collect()
        };
        let reference = read(1.0);
        let other = read(1.25);
        let c = beacon_gain(&other, &reference, &m.g);
        assert!((c - 1.25).abs() < 0.02, "C_b = {c}");
    }
}
