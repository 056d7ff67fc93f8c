//! RSS measurement model of the IR system, thesis §5.1.2.2 Eqs 5.11–5.12 (L5500–5560),
//! MODEL §6: `E = C_b f(cos θ) / d²` with the absorption function `f(c) = α c + β √c`, and
//! `RSS = g(E)` with `g` piecewise quadratic, continuous, C¹ and injective (the cascade
//! amplifier's saturations, Fig 5.14).
//!
//! `g` is stored by its slope profile: knots `E_0 = 0 < E_1 < … < E_K` and the slopes `s_k = g'(E_k)`,
//! with `g'` linear between knots and constant beyond the last one. Integrating a continuous
//! piecewise-linear slope gives a piecewise-quadratic `g` that is continuous and C¹ by
//! construction, and injective exactly when every slope is positive — the three properties the
//! thesis demands (§5.1.2.2, L5642–5648) are then invariants of the representation rather than
//! constraints of the fit. Each segment is also available in the thesis's form `α_s + β_s E + γ_s
//! E²` ([`GainCurve::segment_coeffs`]). For fixed knots, g is linear in `(g(0), s_0 … s_K)`, which
//! is what makes Algorithm 1's `optimize_g` a linear least-squares problem (calibration.rs).
//!
//! The sensor evaluates Eq 5.11 for a station's receivers four at a time (`lanes.rs`); a
//! report's measurements are [`RssSample`]s.

pub(super) mod lanes;

use crate::issue::ConfigIssue;
use crate::math::fmax;
use serde::{Deserialize, Serialize};

/// The receiver's absorption function `f(c) = α c + β √c` of the incidence cosine (Eq 5.11).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Absorption {
    /// α (linear term) [-].
    pub alpha: f64,
    /// β (square-root term) [-].
    pub beta: f64,
}

impl Default for Absorption {
    /// \[chosen\] α = 1.04, β = −0.04: f(1) = 1 (normalises E to "head-on energy at 1 m" for
    /// C_b = 1) and f(cos 72°)/f(1) = 0.299, pinned by the thesis's reason for the 72° cut:
    /// "only 30 % of the light energy or less was absorbed … above this value" (§5.1.2.2, L5823). A
    /// pure cosine would give 0.309; the small negative √c term makes the response slightly
    /// narrower than Lambertian, as a photodiode behind a flat filter window is.
    fn default() -> Self {
        Self {
            alpha: 1.04,
            beta: -0.04,
        }
    }
}

impl Absorption {
    /// `f(c)`, zero for light arriving from behind (c ≤ 0) and never negative.
    #[inline]
    pub fn f(&self, c: f64) -> f64 {
        if c <= 0.0 {
            return 0.0;
        }
        fmax(self.alpha * c + self.beta * c.sqrt(), 0.0)
    }

    /// `f'(c)`; the √c term's derivative is evaluated at `max(c, 1e-3)` so that it stays finite
    /// at grazing incidence (receivers that far off are never selected anyway, 72° cut).
    #[inline]
    pub fn df(&self, c: f64) -> f64 {
        let c = c.max(1e-3);
        self.alpha + 0.5 * self.beta / c.sqrt()
    }
}

/// Most knots a [`GainCurve`] holds (fixed-size storage keeps g inline and cache-friendly).
pub const MAX_KNOTS: usize = 8;

/// The amplifier characteristic `RSS = g(E)` (Eq 5.12), see the module comment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "GainCurveSpec", into = "GainCurveSpec")]
pub struct GainCurve {
    /// Number of knots.
    n: usize,
    /// Knots `E_k` [E units], `E_0 = 0`, increasing.
    knots: [f64; MAX_KNOTS],
    /// Slopes `g'(E_k)` [RSS/E], positive.
    slopes: [f64; MAX_KNOTS],
    /// `g(E_k)` [RSS].
    values: [f64; MAX_KNOTS],
    /// Quadratic coefficient of each segment (0 for the last, unbounded one).
    curv: [f64; MAX_KNOTS],
}

/// The serde form of [`GainCurve`]: `g(0)`, the knots and the slopes at the knots.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainCurveSpec {
    /// `g(0)` \[RSS\].
    pub offset: f64,
    /// Knots `E_k`, starting at 0, increasing [E units].
    pub knots: Vec<f64>,
    /// Slopes `g'(E_k)` at the knots, all > 0 [RSS per E unit].
    pub slopes: Vec<f64>,
}

impl TryFrom<GainCurveSpec> for GainCurve {
    type Error = ConfigIssue;
    fn try_from(s: GainCurveSpec) -> Result<Self, ConfigIssue> {
        GainCurve::new(s.offset, &s.knots, &s.slopes)
    }
}

impl From<GainCurve> for GainCurveSpec {
    fn from(g: GainCurve) -> Self {
        GainCurveSpec {
            offset: g.values[0],
            knots: g.knots().to_vec(),
            slopes: g.slopes().to_vec(),
        }
    }
}

impl Default for GainCurve {
    /// \[chosen\] Two saturating stages (the thesis's receiver has two, §5.1.2.5, L6528): a
    /// high-gain linear part up to E = 0.2 (far beacons, d ≳ 2.2 m head-on), a knee to the second
    /// stage's slope, a linear part up to E = 2 (0.7 m), and a knee into the nearly saturated
    /// regime beyond E = 5 (0.45 m). With the 200-unit detection threshold (E = 0.04) a beacon is
    /// detected head-on out to 5 m and by every receiver within 45° of it out to 4.2 m, the
    /// thesis's "reliable up to 4 m" (§7.1.2.2, L9593). The RSS unit is arbitrary (ADC counts).
    fn default() -> Self {
        GainCurve::new(
            0.0,
            &[0.0, 0.2, 0.6, 2.0, 5.0],
            &[5000.0, 5000.0, 1000.0, 1000.0, 50.0],
        )
        .expect("default gain curve is valid")
    }
}

impl GainCurve {
    /// A curve from `g(0)`, the knots (0 first, increasing) and the positive slopes at them.
    ///
    /// Errors name the offending field of [`GainCurveSpec`] (`knots`, `slopes` or `offset`).
    pub fn new(offset: f64, knots: &[f64], slopes: &[f64]) -> Result<Self, ConfigIssue> {
        if knots.is_empty() || knots.len() != slopes.len() || knots.len() > MAX_KNOTS {
            return Err(ConfigIssue::new(
                "knots",
                format!("knots and slopes of equal length, 1..={MAX_KNOTS}"),
                format!("{} knots and {} slopes", knots.len(), slopes.len()),
            ));
        }
        if knots[0] != 0.0 || knots.windows(2).any(|w| !(w[1] > w[0])) {
            return Err(ConfigIssue::new(
                "knots",
                "knots starting at 0 and increasing strictly",
                format!("{knots:?}"),
            ));
        }
        if !offset.is_finite() {
            return Err(ConfigIssue::new(
                "offset",
                "a finite g(0)",
                offset.to_string(),
            ));
        }
        if slopes.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
            return Err(ConfigIssue::new(
                "slopes",
                "slopes finite and > 0 (g injective)",
                format!("{slopes:?}"),
            ));
        }
        let n = knots.len();
        let mut g = Self {
            n,
            knots: [f64::INFINITY; MAX_KNOTS],
            slopes: [0.0; MAX_KNOTS],
            values: [f64::INFINITY; MAX_KNOTS],
            curv: [0.0; MAX_KNOTS],
        };
        g.knots[..n].copy_from_slice(knots);
        g.slopes[..n].copy_from_slice(slopes);
        g.values[0] = offset;
        for k in 1..n {
            let h = knots[k] - knots[k - 1];
            g.values[k] = g.values[k - 1] + 0.5 * (slopes[k - 1] + slopes[k]) * h;
            g.curv[k - 1] = (slopes[k] - slopes[k - 1]) / (2.0 * h);
        }
        Ok(g)
    }

    /// Knots finite and ≤ 1e6 and every value finite: a curve a config may carry (the
    /// constructor checks order and signs, `IrConfig::issues` this).
    pub fn is_bounded(&self) -> bool {
        let n = self.n;
        self.knots[..n].iter().all(|k| k.abs() <= 1.0e6)
            && self.slopes[..n].iter().all(|s| *s <= 1.0e6)
            && self.values[..n].iter().all(|v| v.is_finite())
            && self.values[0].abs() <= 1.0e6
    }

    /// Knots `E_k`.
    pub fn knots(&self) -> &[f64] {
        &self.knots[..self.n]
    }
    /// Slopes at the knots.
    pub fn slopes(&self) -> &[f64] {
        &self.slopes[..self.n]
    }
    /// `g(0)`.
    pub fn offset(&self) -> f64 {
        self.values[0]
    }

    /// Segment index of energy `e` (the last index means "beyond the last knot"). Unused knots
    /// are +∞, so the scan needs no length test.
    #[inline]
    fn segment(&self, e: f64) -> usize {
        let mut k = 0;
        while k + 1 < MAX_KNOTS && e >= self.knots[k + 1] {
            k += 1;
        }
        k
    }

    /// Quadratic coefficient of segment k (0 beyond the last knot).
    #[inline]
    fn curv(&self, k: usize) -> f64 {
        self.curv[k]
    }

    /// `g(E)` (E < 0 is clamped to 0: no light).
    #[inline]
    pub fn g(&self, e: f64) -> f64 {
        let e = fmax(e, 0.0);
        let k = self.segment(e);
        let t = e - self.knots[k];
        self.values[k] + t * (self.slopes[k] + self.curv(k) * t)
    }

    /// `g'(E)`.
    #[inline]
    pub fn dg(&self, e: f64) -> f64 {
        let e = fmax(e, 0.0);
        let k = self.segment(e);
        self.slopes[k] + 2.0 * self.curv(k) * (e - self.knots[k])
    }

    /// `(g(E), g'(E))` in one segment search.
    #[inline]
    pub fn g_dg(&self, e: f64) -> (f64, f64) {
        let e = fmax(e, 0.0);
        let k = self.segment(e);
        let t = e - self.knots[k];
        let c = self.curv(k);
        (
            self.values[k] + t * (self.slopes[k] + c * t),
            self.slopes[k] + 2.0 * c * t,
        )
    }

    /// `g⁻¹(RSS)`: the segment is chosen by RSS value (g is injective, §5.1.2.2, L5648), then the
    /// quadratic is solved in its cancellation-free form. RSS below `g(0)` maps to 0.
    pub fn inverse(&self, rss: f64) -> f64 {
        if rss <= self.values[0] {
            return 0.0;
        }
        let mut k = 0;
        while k + 1 < MAX_KNOTS && rss >= self.values[k + 1] {
            k += 1;
        }
        let d = rss - self.values[k];
        let (s, c) = (self.slopes[k], self.curv(k));
        // c t² + s t − d = 0 with s > 0, d ≥ 0: t = 2d / (s + √(s² + 4 c d)).
        let disc = (s * s + 4.0 * c * d).max(0.0);
        self.knots[k] + 2.0 * d / (s + disc.sqrt())
    }

    /// Segment `s` in the thesis's form `g_s(E) = α_s + β_s E + γ_s E²` (Eq 5.12, L5629–5642),
    /// valid for `E ∈ [E_s, E_{s+1}]` (the last segment extends to ∞). Returns `(α_s, β_s, γ_s)`.
    pub fn segment_coeffs(&self, s: usize) -> (f64, f64, f64) {
        let (e0, v, sl, c) = (self.knots[s], self.values[s], self.slopes[s], self.curv(s));
        // v + sl (E − e0) + c (E − e0)² expanded.
        (v - sl * e0 + c * e0 * e0, sl - 2.0 * c * e0, c)
    }

    /// Number of segments (including the unbounded last one).
    pub fn n_segments(&self) -> usize {
        self.n
    }

    /// The basis of g for fixed knots: `g(E) = Σ_k w_k(E) p_k` with `p = (g(0), s_0 … s_K)`.
    /// Writes the K+2 weights into `out` (calibration's linear least squares).
    pub fn basis(&self, e: f64, out: &mut [f64]) {
        let n = self.n;
        debug_assert_eq!(out.len(), n + 1);
        out.iter_mut().for_each(|w| *w = 0.0);
        out[0] = 1.0;
        let e = fmax(e, 0.0);
        // Full segments below e contribute h (s_k + s_{k+1}) / 2; the partial one t s_k +
        // t² (s_{k+1} − s_k) / (2h); beyond the last knot, t s_K.
        for k in 0..n {
            if k + 1 < n && e >= self.knots[k + 1] {
                let h = self.knots[k + 1] - self.knots[k];
                out[1 + k] += 0.5 * h;
                out[2 + k] += 0.5 * h;
            } else {
                let t = e - self.knots[k];
                if k + 1 < n {
                    let h = self.knots[k + 1] - self.knots[k];
                    out[1 + k] += t - t * t / (2.0 * h);
                    out[2 + k] += t * t / (2.0 * h);
                } else {
                    out[1 + k] += t;
                }
                break;
            }
        }
    }

    /// A curve with the same knots and new parameters `p = (g(0), s_0 … s_K)`; slopes are
    /// floored at `min_slope` so the result stays injective.
    pub fn with_params(&self, p: &[f64], min_slope: f64) -> Self {
        let slopes: Vec<f64> = p[1..].iter().map(|s| s.max(min_slope)).collect();
        GainCurve::new(p[0], self.knots(), &slopes).expect("knots unchanged, slopes floored")
    }
}

/// One receiver's full RSS model `g(C f(cos θ) / d²)` with its derivative, used by both the
/// simulation (true parameters) and the EKF (believed parameters).
#[derive(Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RssModel {
    /// Absorption f.
    pub f: Absorption,
    /// Amplifier g.
    pub g: GainCurve,
}

impl RssModel {
    /// Absorbed energy `E = C f(c) / d²` (Eq 5.11) for incidence cosine `c` and squared range.
    #[inline]
    pub fn energy(&self, gain: f64, c: f64, d2: f64) -> f64 {
        gain * self.f.f(c) / d2
    }

    /// `RSS = g(E)` (Eq 5.12).
    #[inline]
    pub fn rss(&self, gain: f64, c: f64, d2: f64) -> f64 {
        self.g.g(self.energy(gain, c, d2))
    }

    /// Range at which a beacon of gain `gain` seen at incidence cosine `c` gives `rss`
    /// (the inversion used by the Fig 5.15 initialisation at c = 1).
    pub fn range_for(&self, gain: f64, c: f64, rss: f64) -> f64 {
        let e = self.g.inverse(rss).max(1e-9);
        (gain * self.f.f(c) / e).sqrt()
    }
}

/// One RSS measurement of beacon `beacon` at receiver `receiver` (indices into the believed
/// geometry), above the detection threshold and with a known beacon ID.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RssSample {
    /// Beacon index in the marker.
    pub beacon: u8,
    /// Receiver index.
    pub receiver: u8,
    /// Measured RSS.
    pub rss: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn energy_decays_as_inverse_square_of_range() {
        let m = RssModel::default();
        for d in [0.5, 1.0, 2.0, 3.5] {
            let e1 = m.energy(1.0, 1.0, d * d);
            let e2 = m.energy(1.0, 1.0, 4.0 * d * d);
            assert!((e1 / e2 - 4.0).abs() < 1e-12, "{d}: {}", e1 / e2);
        }
        // And head-on at 1 m is the unit of E (f(1) = 1).
        assert!((m.energy(1.0, 1.0, 1.0) - 1.0).abs() < 1e-12);
        // RSS strictly decreases with range through g.
        let mut last = f64::INFINITY;
        for k in 1..60 {
            let d = 0.1 * k as f64;
            let r = m.rss(1.0, 1.0, d * d);
            assert!(r < last, "{d}");
            last = r;
        }
    }

    #[test]
    fn absorption_decreases_with_incidence_and_pins_the_72_degree_cut() {
        let f = Absorption::default();
        let mut last = f.f(1.0);
        for deg in 1..=90 {
            let v = f.f((deg as f64).to_radians().cos());
            assert!(v < last, "{deg}°: {v} ≥ {last}");
            last = v;
        }
        let r72 = f.f(72f64.to_radians().cos()) / f.f(1.0);
        assert!((0.25..=0.30).contains(&r72), "f(72°)/f(0°) = {r72}");
        assert_eq!(f.f(-0.2), 0.0, "light from behind is not absorbed");
        // Derivative consistent with finite differences.
        let c = 0.6;
        let fd = (f.f(c + 1e-6) - f.f(c - 1e-6)) / 2e-6;
        assert!((fd - f.df(c)).abs() < 1e-6);
    }

    #[test]
    fn gain_curve_is_continuous_c1_and_injective() {
        let g = GainCurve::default();
        for s in 0..g.n_segments() - 1 {
            let e = g.knots()[s + 1];
            let (a0, b0, c0) = g.segment_coeffs(s);
            let (a1, b1, c1) = g.segment_coeffs(s + 1);
            let left = a0 + b0 * e + c0 * e * e;
            let right = a1 + b1 * e + c1 * e * e;
            assert!(
                (left - right).abs() < 1e-9,
                "C0 at E = {e}: {left} vs {right}"
            );
            let dl = b0 + 2.0 * c0 * e;
            let dr = b1 + 2.0 * c1 * e;
            assert!((dl - dr).abs() < 1e-9, "C1 at E = {e}: {dl} vs {dr}");
            // The evaluation agrees with the thesis form on both sides.
            assert!((g.g(e - 1e-9) - left).abs() < 1e-4 && (g.g(e) - right).abs() < 1e-9);
        }
        // Injective: strictly increasing on a fine grid, and g⁻¹ ∘ g = id.
        let mut last = g.g(0.0) - 1.0;
        for k in 0..4000 {
            let e = k as f64 * 0.0025;
            let v = g.g(e);
            assert!(v > last, "not increasing at E = {e}");
            last = v;
            assert!(
                (g.inverse(v) - e).abs() < 1e-9 * (1.0 + e),
                "inverse at {e}"
            );
            let fd = (g.g(e + 1e-7) - g.g((e - 1e-7).max(0.0))) / (e + 1e-7 - (e - 1e-7).max(0.0));
            assert!((fd - g.dg(e)).abs() < 1e-3 * g.dg(e), "g' at {e}");
        }
        // Saturation: the far (high-gain) region is much steeper than the near one.
        assert!(g.dg(0.05) > 50.0 * g.dg(8.0));
        // An invalid curve (non-positive slope → not injective) is refused.
        assert!(GainCurve::new(0.0, &[0.0, 1.0], &[1.0, 0.0]).is_err());
    }

    #[test]
    fn basis_reproduces_g() {
        let g = GainCurve::default();
        let p: Vec<f64> = std::iter::once(g.offset())
            .chain(g.slopes().iter().copied())
            .collect();
        let mut w = vec![0.0; p.len()];
        for e in [0.0, 0.1, 0.2, 0.35, 1.0, 2.0, 3.3, 5.0, 9.0] {
            g.basis(e, &mut w);
            let v: f64 = w.iter().zip(&p).map(|(a, b)| a * b).sum();
            assert!((v - g.g(e)).abs() < 1e-9, "E = {e}: {v} vs {}", g.g(e));
        }
    }

    #[test]
    fn range_inversion_at_zero_incidence() {
        let m = RssModel::default();
        for d in [0.6, 1.3, 2.7, 4.0] {
            let rss = m.rss(1.3, 1.0, d * d);
            assert!((m.range_for(1.3, 1.0, rss) - d).abs() < 1e-9);
        }
    }
}
