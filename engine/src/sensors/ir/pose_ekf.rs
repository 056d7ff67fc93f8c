//! Relative pose of one neighbour marker from its beacons' RSS, thesis §5.1.2.2 Eqs 5.13–5.15
//! (L5700–5850), Fig 5.15, Appendix A; MODEL §6.
//!
//! One EKF per neighbour on `x = (x_ij, y_ij, z_ij, ψ_ij)` in the observer's body (marker) frame
//! B_i, the marker taken as horizontal (`R_ij = R_ψij`, §5.1.2.2, L5683). Prediction is a random
//! walk (Eq 5.14) whose step σ is the largest relative speed times the elapsed time. Each selected
//! RSS is one scalar update (Eq 5.15) with `h = g(C_b f(cos θ) / d²)`, the beacon at
//! `x_ij + R_ψ x_b` (Eq 5.13), and `σ = 2 % of the RSS` [thesis §7.1.2.1, L9240–9242]. Sequential
//! scalar updates relinearise after each RSS, and need no matrix inverse. Which RSS a report fuses
//! is the selection of §5.1.2.2, L5805–5850 (`selection.rs`), made at the current estimate.
//!
//! Initialisation (Fig 5.15): from the strongest RSS, the beacon is put on that receiver's
//! heading at the range that inverts the model at zero incidence, with ψ_ij such that the beacon
//! faces the observer; P = I. The sensor (`IrSensor::measure`) turns that guess into four
//! quarter-turn hypotheses, fits each to the first report with [`PoseEkf::iterated_update`] and
//! keeps the best fit.

use super::config::EstimatorConfig;
use super::geometry::{IrGeometry, Receiver};
use super::rss::RssSample;
use super::selection::{BeaconsAt, MAX_BEACONS, SelectionRule, SortKey, select_with};
use crate::math::{fmax, inv_spd4, wrap_pi};
use nalgebra::{Matrix4, Vector3, Vector4};

/// RSS predicted together by the information-form update ([`PoseEkf::predict_lanes`]).
const PREDICT_LANES: usize = 4;
/// (row, column) of the upper triangle of a 4×4 matrix, column by column.
const UPPER4: [(usize, usize); 10] = [
    (0, 0),
    (0, 1),
    (1, 1),
    (0, 2),
    (1, 2),
    (2, 2),
    (0, 3),
    (1, 3),
    (2, 3),
    (3, 3),
];

/// The per-neighbour EKF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PoseEkf {
    /// `(x, y, z, ψ)` of the marker in B_i [m, rad].
    pub x: Vector4<f64>,
    /// Covariance.
    pub p: Matrix4<f64>,
    /// Time of the last update \[s\].
    pub last_update_s: f64,
    /// Reports fused since (re-)initialisation.
    pub reports: u32,
    /// Whether the filter holds an estimate.
    pub initialised: bool,
}

impl Default for PoseEkf {
    fn default() -> Self {
        Self {
            x: Vector4::zeros(),
            p: Matrix4::identity(),
            last_update_s: f64::NEG_INFINITY,
            reports: 0,
            initialised: false,
        }
    }
}

/// Beacon position in B_i for the estimate `x` (Eq 5.13) and its derivative in ψ.
#[inline]
fn beacon_pos(x: &Vector4<f64>, xb: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let (s, c) = x[3].sin_cos();
    let rot = Vector3::new(c * xb.x - s * xb.y, s * xb.x + c * xb.y, xb.z);
    let drot = Vector3::new(-s * xb.x - c * xb.y, c * xb.x - s * xb.y, 0.0);
    (Vector3::new(x[0], x[1], x[2]) + rot, drot)
}

impl PoseEkf {
    /// Incidence cosine of sample `s` under the current estimate.
    #[inline]
    pub fn cos_incidence(&self, geom: &IrGeometry, s: &RssSample) -> f64 {
        let (pb, _) = beacon_pos(&self.x, &geom.beacons[s.beacon as usize].pos_b);
        let r = &geom.receivers[s.receiver as usize];
        let d = pb - r.pos_b;
        r.heading_b.dot(&d) / d.norm().max(1e-9)
    }

    /// Every beacon's position in B_i under the current estimate (Eq 5.13) and its derivative
    /// in ψ, from one `sin_cos`: the linearisation point of a whole report. The selection's
    /// incidence test and the information-form update read the same table (the prediction
    /// does not move `x`, so one per report serves both).
    pub fn beacons_at(&self, geom: &IrGeometry) -> BeaconsAt {
        let (sn, cs) = self.x[3].sin_cos();
        let mut at = [(Vector3::zeros(), Vector3::zeros(), 0.0); MAX_BEACONS];
        for (a, b) in at.iter_mut().zip(&geom.beacons) {
            let (pb, dpb) = self.beacon_pos_sc(&b.pos_b, sn, cs);
            *a = (pb, dpb, b.gain);
        }
        at
    }

    /// Fig 5.15 initialisation from the strongest sample.
    pub fn initialise(&mut self, geom: &IrGeometry, s: &RssSample, t_s: f64) {
        let r = &geom.receivers[s.receiver as usize];
        let b = &geom.beacons[s.beacon as usize];
        let d = r
            .model
            .range_for(b.gain, 1.0, s.rss / r.rss_factor)
            .clamp(0.05, 20.0);
        let u = r.heading_b;
        let pb = r.pos_b + u * d;
        // The beacon faces the observer: R_ψ (beacon heading) = −(horizontal bearing).
        let psi = if u.xy().norm() > 1e-6 {
            wrap_pi((-u.y).atan2(-u.x) - b.heading_b.y.atan2(b.heading_b.x))
        } else {
            0.0
        };
        let (s_, c_) = psi.sin_cos();
        let xb = b.pos_b;
        let rot = Vector3::new(c_ * xb.x - s_ * xb.y, s_ * xb.x + c_ * xb.y, xb.z);
        let centre = pb - rot;
        self.x = Vector4::new(centre.x, centre.y, centre.z, psi);
        self.p = Matrix4::identity();
        self.last_update_s = t_s;
        self.reports = 0;
        self.initialised = true;
    }

    /// The state turned by `dpsi` about beacon `beacon` (which keeps its position): the other
    /// hypotheses of the 90°-symmetric marker at initialisation.
    pub fn turned_about_beacon(&self, geom: &IrGeometry, beacon: u8, dpsi: f64) -> Vector4<f64> {
        let xb = geom.beacons[beacon as usize].pos_b;
        let (sn, cs) = self.x[3].sin_cos();
        let (pb, _) = self.beacon_pos_sc(&xb, sn, cs);
        let psi = wrap_pi(self.x[3] + dpsi);
        let (s_, c_) = psi.sin_cos();
        let rot = Vector3::new(c_ * xb.x - s_ * xb.y, s_ * xb.x + c_ * xb.y, xb.z);
        let c = pb - rot;
        Vector4::new(c.x, c.y, c.z, psi)
    }

    /// Sum of squared relative RSS residuals of the samples `sel` at the current state (a
    /// sample predicted unseeable counts 1).
    pub fn residual(&self, geom: &IrGeometry, samples: &[RssSample], sel: &[u16]) -> f64 {
        let (sn, cs) = self.x[3].sin_cos();
        sel.iter()
            .map(|&q| {
                let s = &samples[q as usize];
                match self.predict_rss_sc(geom, s, sn, cs) {
                    Some((h, _)) => ((s.rss - h) / s.rss.max(1e-12)).powi(2),
                    None => 1.0,
                }
            })
            .sum()
    }

    /// The selection of §5.1.2.2, L5805–5850 ([`select_with`]) at the current estimate: the chosen
    /// sample indices into `sel` (`keys` is scratch).
    pub fn select_at(
        &self,
        geom: &IrGeometry,
        rule: &SelectionRule,
        samples: &[RssSample],
        keys: &mut Vec<SortKey>,
        sel: &mut Vec<u16>,
    ) {
        select_with(geom, rule, samples, &self.beacons_at(geom), keys, sel);
    }

    /// The Eq 5.15 measurement term of the samples `sel` at the current estimate, whitened by
    /// σ = `noise_frac` × RSS: `Σ h hᵀ / σ²`, `Σ h ν / σ²`, `Σ ν² / σ²` (a sample the estimate
    /// puts behind its receiver counts a relative residual of 1, as in [`Self::residual`]),
    /// the number of samples modelled and the mask of their beacons.
    fn report_normal_equations(
        &self,
        geom: &IrGeometry,
        samples: &[RssSample],
        sel: &[u16],
        noise_frac: f64,
    ) -> (Matrix4<f64>, Vector4<f64>, f64, u32, u32) {
        let (sn, cs) = self.x[3].sin_cos();
        let (mut a, mut b, mut cost) = (Matrix4::zeros(), Vector4::zeros(), 0.0);
        let (mut n, mut mask) = (0u32, 0u32);
        for &q in sel {
            let s = &samples[q as usize];
            let inv_sigma = 1.0 / (noise_frac * s.rss.max(1e-9));
            match self.predict_rss_sc(geom, s, sn, cs) {
                Some((h_x, h)) => {
                    let hw = h * inv_sigma;
                    let nu = (s.rss - h_x) * inv_sigma;
                    a += hw * hw.transpose();
                    b += hw * nu;
                    cost += nu * nu;
                    n += 1;
                    mask |= 1 << s.beacon;
                }
                None => cost += (1.0 / noise_frac).powi(2),
            }
        }
        (a, b, cost, n, mask)
    }

    /// The iterated EKF update (IEKF) of one report from the prior `(x, P)` held by the filter:
    /// Gauss–Newton on the MAP cost `Σ ((z − h(x)) / σ)² + (x − x₀)ᵀ P₀⁻¹ (x − x₀)` of the report's
    /// selected RSS (Eq 5.15 with σ = 2 % of the RSS, §7.1.2.1, L9240–9242), relinearising all of
    /// them at each iterate and redoing the selection (§5.1.2.2, L5805–5850) there, with
    /// Levenberg–Marquardt damping: a step is kept only when the cost falls. For the Fig 5.15
    /// start, whose position can be tens of centimetres off: the one-RSS-at-a-time updates of
    /// [`Self::update_all`] from P = I fuse the largest RSS first at full gain, and that sample
    /// alone can swing ψ_ij into the other basin of the 90°-symmetric marker (observed: a start at
    /// the true ψ_ij, 0.6 m low, turned to the mirror, 175° off); the whole-report step does not
    /// depend on the order. On return `x` is the MAP estimate and `P = (P₀⁻¹ + Σ h hᵀ / σ²)⁻¹` at
    /// it, the IEKF posterior (the report counts once); `sel` holds the selection there. Returns
    /// the number of RSS modelled and the mask of their beacons; `(0, 0)` with the state unchanged
    /// when the prior is singular or no step converges to a finite estimate.
    pub fn iterated_update(
        &mut self,
        geom: &IrGeometry,
        cfg: &EstimatorConfig,
        samples: &[RssSample],
        max_iterations: usize,
        keys: &mut Vec<SortKey>,
        sel: &mut Vec<u16>,
    ) -> (u32, u32) {
        let x0 = self.x;
        let Some(p0_inv) = self.p.try_inverse() else {
            return (0, 0);
        };
        let nf = cfg.rss_noise_frac;
        let rule = SelectionRule::new(cfg);
        let prior = |x: &Vector4<f64>| {
            let mut d = x - x0;
            d[3] = wrap_pi(d[3]);
            (d, d.dot(&(p0_inv * d)))
        };
        self.select_at(geom, &rule, samples, keys, sel);
        let (mut a, mut b, mut cd, mut n, mut mask) =
            self.report_normal_equations(geom, samples, sel, nf);
        let mut lambda = 1e-3;
        for _ in 0..max_iterations {
            let (d, cp) = prior(&self.x);
            let cost = cd + cp;
            let h = a + p0_inv;
            let g = b - p0_inv * d;
            // Levenberg–Marquardt: damp along the diagonal until a step lowers the cost.
            let mut step = None;
            while lambda < 1e8 {
                let mut hd = h;
                for k in 0..4 {
                    hd[(k, k)] *= 1.0 + lambda;
                }
                let Some(dx) = hd.cholesky().map(|c| c.solve(&g)) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut trial = *self;
                trial.x += dx;
                trial.x[3] = wrap_pi(trial.x[3]);
                let (_, _, cd_t, _, _) = trial.report_normal_equations(geom, samples, sel, nf);
                let c_t = cd_t + prior(&trial.x).1;
                if c_t.is_finite() && trial.x.iter().all(|v| v.is_finite()) && c_t < cost {
                    lambda = (lambda * 0.1).max(1e-9);
                    step = Some((trial.x, dx));
                    break;
                }
                lambda *= 10.0;
            }
            let Some((x, dx)) = step else { break };
            self.x = x;
            self.select_at(geom, &rule, samples, keys, sel);
            (a, b, cd, n, mask) = self.report_normal_equations(geom, samples, sel, nf);
            // Converged: the step is below 0.1 mm and 0.01°.
            if dx.fixed_rows::<3>(0).norm() < 1e-4 && dx[3].abs() < 1.7e-4 {
                break;
            }
        }
        let Some(p) = (a + p0_inv).try_inverse() else {
            self.x = x0;
            return (0, 0);
        };
        self.p = 0.5 * (p + p.transpose());
        (n, mask)
    }

    /// Eq 5.14 random-walk prediction to `t_s`.
    pub fn predict(&mut self, cfg: &EstimatorConfig, t_s: f64) {
        let dt = (t_s - self.last_update_s).max(0.0);
        let qx = (cfg.max_rel_speed_mps * dt).powi(2);
        let qpsi = (cfg.max_rel_yaw_rate_dps.to_radians() * dt).powi(2);
        for k in 0..3 {
            self.p[(k, k)] += qx;
        }
        self.p[(3, 3)] += qpsi;
    }

    /// Predicted RSS of sample `s` (Eq 5.15 without noise) and `∂h/∂x`; `None` when the
    /// estimate puts the beacon behind the receiver (the model says nothing there).
    #[inline]
    pub fn predict_rss(&self, geom: &IrGeometry, s: &RssSample) -> Option<(f64, Vector4<f64>)> {
        let (sn, cs) = self.x[3].sin_cos();
        self.predict_rss_sc(geom, s, sn, cs)
    }

    /// [`Self::predict_rss`] with `sin ψ`, `cos ψ` given.
    #[inline]
    fn predict_rss_sc(
        &self,
        geom: &IrGeometry,
        s: &RssSample,
        sn: f64,
        cs: f64,
    ) -> Option<(f64, Vector4<f64>)> {
        let (pb, dpb_dpsi) = self.beacon_pos_sc(&geom.beacons[s.beacon as usize].pos_b, sn, cs);
        let gain = geom.beacons[s.beacon as usize].gain;
        Self::predict_rss_at(geom, s, &pb, &dpb_dpsi, gain)
    }

    /// Beacon `xb` (marker frame) in B_i under the estimate (Eq 5.13), and its derivative in ψ,
    /// with `sin ψ`, `cos ψ` given.
    #[inline]
    fn beacon_pos_sc(&self, xb: &Vector3<f64>, sn: f64, cs: f64) -> (Vector3<f64>, Vector3<f64>) {
        let rot = Vector3::new(cs * xb.x - sn * xb.y, sn * xb.x + cs * xb.y, xb.z);
        let dpb_dpsi = Vector3::new(-sn * xb.x - cs * xb.y, cs * xb.x - sn * xb.y, 0.0);
        (
            Vector3::new(self.x[0], self.x[1], self.x[2]) + rot,
            dpb_dpsi,
        )
    }

    /// [`Self::predict_rss`] for the beacon at `pb` (B_i) with `∂pb/∂ψ = dpb_dpsi`.
    #[inline]
    fn predict_rss_at(
        geom: &IrGeometry,
        s: &RssSample,
        pb: &Vector3<f64>,
        dpb_dpsi: &Vector3<f64>,
        gain: f64,
    ) -> Option<(f64, Vector4<f64>)> {
        let (hx, h, ok) = Self::predict_lanes::<1>(geom, [s], [(pb, dpb_dpsi, gain)]);
        ok[0].then_some((hx[0], h[0]))
    }

    /// Eq 5.15's prediction and `∂h/∂x` for `N` samples at once, each with its beacon's
    /// position and ψ-derivative in B_i; lane k is valid when the estimate puts the beacon in
    /// front of the receiver (`c > 0.02`; the model says nothing behind it). Everything up to
    /// the energy and its gradient is the same straight-line arithmetic on every lane, which
    /// the compiler packs (its two divisions and two square roots per RSS were the longest
    /// chain of the information-form update); g and g' are then read per lane.
    #[inline(always)]
    fn predict_lanes<const N: usize>(
        geom: &IrGeometry,
        s: [&RssSample; N],
        at: [(&Vector3<f64>, &Vector3<f64>, f64); N],
    ) -> ([f64; N], [Vector4<f64>; N], [bool; N]) {
        let (mut d, mut hd, mut alpha, mut beta, mut gain) =
            ([[0.0; N]; 3], [[0.0; N]; 3], [0.0; N], [0.0; N], [0.0; N]);
        // Each lane's receiver is looked up once (a 350-byte stride: one multiply and bounds
        // check per lookup) and read again for g below.
        let rs: [&Receiver; N] = std::array::from_fn(|k| &geom.receivers[s[k].receiver as usize]);
        for k in 0..N {
            let r = rs[k];
            let pb = at[k].0;
            for a in 0..3 {
                d[a][k] = pb[a] - r.pos_b[a];
                hd[a][k] = r.heading_b[a];
            }
            (alpha[k], beta[k]) = (r.model.f.alpha, r.model.f.beta);
            gain[k] = at[k].2;
        }
        let (mut c, mut e, mut de) = ([0.0; N], [0.0; N], [[0.0; N]; 3]);
        for k in 0..N {
            let d2 = fmax(
                d[0][k] * d[0][k] + d[1][k] * d[1][k] + d[2][k] * d[2][k],
                1e-6,
            );
            let inv_dn = 1.0 / d2.sqrt();
            let inv_d2 = inv_dn * inv_dn;
            c[k] = (hd[0][k] * d[0][k] + hd[1][k] * d[1][k] + hd[2][k] * d[2][k]) * inv_dn;
            // f and f' share √c (clamped where the lane is invalid, to stay finite).
            let cc = fmax(c[k], 0.02);
            let sc = cc.sqrt();
            let fv = fmax(alpha[k] * cc + beta[k] * sc, 0.0);
            let dfv = alpha[k] + 0.5 * beta[k] / fmax(sc, 0.0316);
            e[k] = gain[k] * fv * inv_d2;
            // ∂c/∂pb = (h − c u) / |d|, ∂(1/d²)/∂pb = −2 d / d⁴.
            for a in 0..3 {
                let dc = (hd[a][k] - d[a][k] * (cc * inv_dn)) * inv_dn;
                de[a][k] = (dc * (dfv * inv_d2) - d[a][k] * (2.0 * fv * inv_d2 * inv_d2)) * gain[k];
            }
        }
        let mut hx = [0.0; N];
        let mut h = [Vector4::zeros(); N];
        let mut ok = [false; N];
        for k in 0..N {
            let r = rs[k];
            let (gv, dg) = r.model.g.g_dg(e[k]);
            let g = r.rss_factor * dg;
            let dpb = at[k].1;
            let dpsi = de[0][k] * dpb.x + de[1][k] * dpb.y + de[2][k] * dpb.z;
            h[k] = Vector4::new(de[0][k] * g, de[1][k] * g, de[2][k] * g, dpsi * g);
            hx[k] = r.rss_factor * gv;
            ok[k] = c[k] > 0.02;
        }
        (hx, h, ok)
    }

    /// One chunk of the information-form update of [`Self::update_all_at`]: the RSS `chunk`
    /// (at most `N` indices into `samples`) predicted together in `N` lanes at the beacons
    /// `at`, and each valid one's `h hᵀ / r` added to the upper triangle `upper` and `h ν / r`
    /// to `b`, in the order of `chunk`; `fused` and `mask` count them and their beacons.
    #[inline(always)]
    // Inner loop of the per-report hot path: the arguments stay in registers, where a struct
    // of them would be re-borrowed per call.
    #[allow(clippy::too_many_arguments)]
    fn fuse_lanes<const N: usize>(
        geom: &IrGeometry,
        samples: &[RssSample],
        chunk: &[u16],
        at: &BeaconsAt,
        noise_frac: f64,
        upper: &mut [f64; 10],
        b: &mut Vector4<f64>,
        fused: &mut u32,
        mask: &mut u32,
    ) {
        // A short chunk repeats its first sample in the unused lanes (ignored).
        let ss: [&RssSample; N] =
            std::array::from_fn(|k| &samples[chunk[if k < chunk.len() { k } else { 0 }] as usize]);
        // Beacon indices are below MAX_BEACONS (the table's length, a power of two; the
        // selection indexes its lists the same way): the mask replaces a bounds check.
        let ats = ss.map(|s| {
            debug_assert!((s.beacon as usize) < MAX_BEACONS);
            let (pb, dpb, gain) = &at[s.beacon as usize % MAX_BEACONS];
            (pb, dpb, *gain)
        });
        let (hxs, hs, oks) = Self::predict_lanes(geom, ss, ats);
        for k in 0..chunk.len().min(N) {
            if !oks[k] {
                continue;
            }
            let (s, h) = (ss[k], hs[k]);
            let sigma = noise_frac * fmax(s.rss, 1e-9);
            let w = 1.0 / (sigma * sigma);
            // h hᵀ / r on the upper triangle (mirrored once by the caller), in registers.
            let hw = h * w;
            for (u, &(r, c)) in upper.iter_mut().zip(&UPPER4) {
                *u += hw[r] * h[c];
            }
            *b += hw * (s.rss - hxs[k]);
            *fused += 1;
            *mask |= 1 << s.beacon;
        }
    }

    /// Eq 5.15 scalar update with one RSS; returns whether it was fused.
    #[inline]
    pub fn update(&mut self, geom: &IrGeometry, s: &RssSample, noise_frac: f64) -> bool {
        let (sn, cs) = self.x[3].sin_cos();
        let ok = self.update_sc(geom, s, noise_frac, sn, cs);
        self.x[3] = wrap_pi(self.x[3]);
        ok
    }

    /// The scalar EKF update of [`kalman::update_scalar`] written out for the 4-state filter:
    /// one division, and the covariance downdate on the upper triangle, mirrored.
    #[inline]
    fn update_sc(
        &mut self,
        geom: &IrGeometry,
        s: &RssSample,
        noise_frac: f64,
        sn: f64,
        cs: f64,
    ) -> bool {
        let Some((h_x, h)) = self.predict_rss_sc(geom, s, sn, cs) else {
            return false;
        };
        let sigma = noise_frac * s.rss.max(1e-9);
        let ph: Vector4<f64> = self.p * h;
        let sv = h.dot(&ph) + sigma * sigma;
        if !(sv > 0.0 && sv.is_finite()) {
            return false;
        }
        let k = ph * (1.0 / sv);
        self.x += k * (s.rss - h_x);
        for j in 0..4 {
            for i in 0..=j {
                let v = self.p[(i, j)] - k[i] * ph[j];
                self.p[(i, j)] = v;
                self.p[(j, i)] = v;
            }
        }
        true
    }

    /// The updates of one report, in the order of `sel` (indices into `samples`).
    ///
    /// While the filter is young (fewer than `relinearize_reports` reports since the Fig 5.15
    /// initialisation, which can be tens of centimetres and degrees off) each RSS is a scalar
    /// update relinearised at the latest estimate. Afterwards the estimate moves by at most a
    /// random-walk step per report, so all RSS of the report are linearised at the predicted
    /// state and fused at once in information form, `P⁺⁻¹ = P⁻¹ + Σ h hᵀ / r`,
    /// `x⁺ = x + P⁺ Σ h ν / r` — algebraically the same as the sequential scalar updates with
    /// that linearisation, but without their serial chain of divisions. Returns the number
    /// fused and the mask of beacons they came from.
    pub fn update_all(
        &mut self,
        geom: &IrGeometry,
        samples: &[RssSample],
        sel: &[u16],
        noise_frac: f64,
        relinearize_reports: u32,
    ) -> (u32, u32) {
        let at = self.beacons_at(geom);
        self.update_all_at(geom, samples, sel, noise_frac, relinearize_reports, &at)
    }

    /// [`Self::update_all`] with the beacons' positions under the current estimate given
    /// ([`Self::beacons_at`], shared with the selection of the same report).
    pub fn update_all_at(
        &mut self,
        geom: &IrGeometry,
        samples: &[RssSample],
        sel: &[u16],
        noise_frac: f64,
        relinearize_reports: u32,
        at: &BeaconsAt,
    ) -> (u32, u32) {
        let (mut fused, mut mask) = (0, 0u32);
        if self.reports >= relinearize_reports {
            let Some(mut info) = inv_spd4(&self.p) else {
                return (0, 0);
            };
            // One linearisation point for the whole report (`at`): each beacon's position and
            // its ψ-derivative are computed once, not once per RSS.
            let mut b = Vector4::zeros();
            // The upper triangle of the information matrix, accumulated outside the matrix.
            // (A loop over the constant index table unrolls to ten loads; `UPPER4.map` was an
            // out-of-line call with a bounds check per entry.)
            let mut upper = [0.0; 10];
            for (u, &(r, c)) in upper.iter_mut().zip(&UPPER4) {
                *u = info[(r, c)];
            }
            let mut chunks = sel.chunks_exact(PREDICT_LANES);
            for chunk in &mut chunks {
                Self::fuse_lanes::<PREDICT_LANES>(
                    geom, samples, chunk, at, noise_frac, &mut upper, &mut b, &mut fused, &mut mask,
                );
            }
            // The short last chunk: one or two RSS take the two-lane prediction (one packed
            // pair, about half the arithmetic of four lanes), three the four-lane one. Each lane
            // is the same arithmetic whatever the width, so the result does not depend on it.
            match chunks.remainder() {
                [] => {}
                rest @ ([_] | [_, _]) => Self::fuse_lanes::<2>(
                    geom, samples, rest, at, noise_frac, &mut upper, &mut b, &mut fused, &mut mask,
                ),
                rest => Self::fuse_lanes::<PREDICT_LANES>(
                    geom, samples, rest, at, noise_frac, &mut upper, &mut b, &mut fused, &mut mask,
                ),
            }
            if fused == 0 {
                return (0, 0);
            }
            for (&u, &(r, c)) in upper.iter().zip(&UPPER4) {
                info[(r, c)] = u;
            }
            // inv_spd4 reads the upper triangle and returns an exactly symmetric inverse.
            let Some(p) = inv_spd4(&info) else {
                return (0, 0);
            };
            self.p = p;
            self.x += self.p * b;
        } else {
            let (mut sn, mut cs) = self.x[3].sin_cos();
            for &q in sel {
                let s = &samples[q as usize];
                if self.update_sc(geom, s, noise_frac, sn, cs) {
                    fused += 1;
                    mask |= 1 << s.beacon;
                    (sn, cs) = self.x[3].sin_cos();
                }
            }
        }
        self.x[3] = wrap_pi(self.x[3]);
        (fused, mask)
    }

    /// Bearing (azimuth in B_i), elevation and range of the estimate.
    pub fn spherical(&self) -> (f64, f64, f64) {
        let v = Vector3::new(self.x[0], self.x[1], self.x[2]);
        let r = v.norm();
        (v.y.atan2(v.x), (v.z / r.max(1e-12)).asin(), r)
    }
}

#[cfg(test)]
mod tests {
    use super::super::geometry::GeometryConfig;
    use super::super::rss::RssModel;
    use super::super::selection::select;
    use super::*;

    /// Asserts the estimate `x` within 1 cm and 1° of `truth` (the case said by `case`) and
    /// folds its position \[m\] and yaw \[deg\] errors into the `worst` seen so far.
    fn assert_converged(
        x: &Vector4<f64>,
        truth: &Vector4<f64>,
        case: &str,
        worst: &mut (f64, f64),
    ) {
        let ep = (x - truth).fixed_rows::<3>(0).norm();
        let ey = wrap_pi(x[3] - truth[3]).abs().to_degrees();
        *worst = (worst.0.max(ep), worst.1.max(ey));
        assert!(
            ep < 0.01 && ey < 1.0,
            "truth {truth:?}{case}: {ep:.4} m, {ey:.2}°"
        );
    }

    fn geom() -> IrGeometry {
        IrGeometry::design(&GeometryConfig::default(), 0.17, &RssModel::default())
    }

    /// clears `threshold` (no occlusion model here: the EKF is tested on its own).
    fn synth(g: &IrGeometry, x: &Vector4<f64>, threshold: f64) -> Vec<RssSample> {
        let mut out = Vec::new();
        for (m, b) in g.beacons.iter().enumerate() {
            let (pb, _) = beacon_pos(x, &b.pos_b);
            for (n, r) in g.receivers.iter().enumerate() {
                let d = pb - r.pos_b;
                let c = r.heading_b.dot(&d) / d.norm();
                let rss = r.model.rss(b.gain, c, d.norm_squared());
                if c > 0.0 && rss >= threshold {
                    out.push(RssSample {
                        beacon: m as u8,
                        receiver: n as u8,
                        rss,
                    });
                }
            }
        }
        out
    }

    fn strongest(s: &[RssSample]) -> RssSample {
        *s.iter().max_by(|a, b| a.rss.total_cmp(&b.rss)).unwrap()
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let g = geom();
        let mut ekf = PoseEkf {
            x: Vector4::new(1.2, 0.4, 0.3, 0.7),
            ..Default::default()
        };
        let s = RssSample {
            beacon: 2,
            receiver: 1,
            rss: 0.0,
        };
        let (h0, h) = ekf.predict_rss(&g, &s).unwrap();
        for k in 0..4 {
            let x0 = ekf.x;
            ekf.x[k] += 1e-6;
            let (h1, _) = ekf.predict_rss(&g, &s).unwrap();
            ekf.x = x0;
            let fd = (h1 - h0) / 1e-6;
            assert!(
                (fd - h[k]).abs() < 1e-3 * (1.0 + h[k].abs()),
                "∂h/∂x{k}: {fd} vs {}",
                h[k]
            );
        }
    }

    #[test]
    fn ekf_converges_from_the_fig_5_15_initialisation_on_noise_free_rss() {
        let g = geom();
        let cfg = EstimatorConfig::default();
        let mut order = Vec::new();
        let mut sel = Vec::new();
        let mut worst: (f64, f64) = (0.0, 0.0);
        // Ranges 0.8–3 m, bearings all round, elevations up to 60°, any relative yaw.
        let mut cases = Vec::new();
        for (k, &r) in [0.8, 1.5, 2.2, 3.0].iter().enumerate() {
            for b in 0..8 {
                let beta = (b as f64 * 45.0 + 10.0 * k as f64 + 7.0).to_radians();
                let el = ((b % 4) as f64 * 20.0 - 10.0).to_radians();
                let psi = (b as f64 * 73.0 - 150.0).to_radians();
                cases.push(Vector4::new(
                    r * el.cos() * beta.cos(),
                    r * el.cos() * beta.sin(),
                    r * el.sin(),
                    wrap_pi(psi),
                ));
            }
        }
        for truth in cases {
            let samples = synth(&g, &truth, 200.0);
            let mut ekf = PoseEkf::default();
            ekf.initialise(&g, &strongest(&samples), 0.0);
            let init_err = (ekf.x - truth).fixed_rows::<3>(0).norm();
            for k in 1..=60 {
                ekf.predict(&cfg, k as f64 / 83.3);
                let e = ekf;
                let cm = cfg.max_incidence_deg.to_radians().cos();
                select(
                    &samples,
                    &g,
                    &SelectionRule::new(&cfg),
                    |s| e.cos_incidence(&g, s) >= cm,
                    &mut order,
                    &mut sel,
                );
                ekf.update_all(
                    &g,
                    &samples,
                    &sel,
                    cfg.rss_noise_frac,
                    cfg.relinearize_reports,
                );
                ekf.last_update_s = k as f64 / 83.3;
                ekf.reports += 1; // past `relinearize_reports` the batch update takes over
            }
            let case = format!(": init error {init_err:.2} m →");
            assert_converged(&ekf.x, &truth, &case, &mut worst);
        }
        println!(
            "EKF after 60 noise-free reports: worst position error {:.2e} m, yaw {:.2e}°",
            worst.0, worst.1
        );
    }

    #[test]
    fn the_best_quarter_turn_fitted_by_the_iterated_update_is_the_truth() {
        // The initialisation of IrSensor::measure on noise-free RSS: the Fig 5.15 guess turned
        // by each quarter-turn about the strongest beacon, each fitted to the report by the
        // iterated update, the lowest residual kept — with all beacons seen, and with the one
        // farthest from the observer hidden (by the marker's own body in the sensor).
        let g = geom();
        let cfg = EstimatorConfig::default();
        let (mut keys, mut sel) = (Vec::new(), Vec::new());
        let mut worst: (f64, f64) = (0.0, 0.0);
        for (k, &r) in [0.8, 1.5, 2.6, 3.0].iter().enumerate() {
            for b in 0..8 {
                let beta = (b as f64 * 45.0 + 10.0 * k as f64).to_radians();
                let el = ((b % 4) as f64 * 15.0).to_radians();
                let psi = wrap_pi((b as f64 * 73.0 - 150.0 + 40.0 * k as f64).to_radians());
                let truth = Vector4::new(
                    r * el.cos() * beta.cos(),
                    r * el.cos() * beta.sin(),
                    r * el.sin(),
                    psi,
                );
                for hide_far in [false, true] {
                    let mut samples = synth(&g, &truth, 200.0);
                    if hide_far {
                        let far = (0..g.beacons.len())
                            .max_by(|&a, &b| {
                                let d = |m: usize| beacon_pos(&truth, &g.beacons[m].pos_b).0.norm();
                                d(a).total_cmp(&d(b))
                            })
                            .unwrap() as u8;
                        samples.retain(|s| s.beacon != far);
                    }
                    let s0 = strongest(&samples);
                    let mut base = PoseEkf::default();
                    base.initialise(&g, &s0, 0.0);
                    let mut best: Option<(f64, Vector4<f64>)> = None;
                    for q in 0..4 {
                        let mut c = base;
                        c.x = base.turned_about_beacon(
                            &g,
                            s0.beacon,
                            std::f64::consts::FRAC_PI_2 * q as f64,
                        );
                        let (n, _) = c.iterated_update(&g, &cfg, &samples, 20, &mut keys, &mut sel);
                        assert!(n > 0 && c.p.iter().all(|v| v.is_finite()));
                        let cost = c.residual(&g, &samples, &sel) / sel.len() as f64;
                        if best.is_none_or(|b| cost < b.0) {
                            best = Some((cost, c.x));
                        }
                    }
                    let x = best.unwrap().1;
                    let case = format!(", far beacon hidden {hide_far}");
                    assert_converged(&x, &truth, &case, &mut worst);
                }
            }
        }
        println!(
            "best quarter-turn fit: worst position error {:.2e} m, yaw {:.2e}°",
            worst.0, worst.1
        );
    }
}
