//! Field-of-view (inter-edge aperture) control, thesis §5.2.1.1, Eqs 5.20–5.22 and Proposition 1
//! (L6719–L7220).
//!
//! Signs follow MODEL.md §0/§7 (authoritative over the flattened print):
//! - 5.20 `ω_z,d = k_ψ (½(β_ij + β_ik) − β_s)`, *without* the printed leading minus: with
//!   `dβ/dt = −ψ̇` for a static neighbour, a pair further left than the sensor direction turns i
//!   left, which brings the pair's bisector back onto β_s.
//! - 5.21 `a″_h = á_h + k_α (α_kij,d − α_kij)(K r_ci + K⊥ r_c⊥i)`, with r_ci the unit vector from i
//!   to its weighted local centre `C_i = Σ L_ij x_ij` (5.22) and `r_c⊥i = I_z × r_ci`.
//!
//! **Which pair.** The thesis selects "the two neighbors j and k that form the largest measured
//! inter-edge aperture" (L6810): [`largest_aperture_pair`] takes the pair with the largest
//! unsigned angle α_jik ∈ [0, π] between the measured horizontal relative positions. While every
//! neighbour is inside a FOV narrower than 180° this is exactly the pair of outermost bearings
//! (Fig 5.21: every other aperture is contained in it), so the bisector of that pair is the
//! centre of the occupied sector. Ties go to the first pair in `nbrs` order (deterministic).
//!
//! **K and K⊥.** The proof (L7040–L7200) picks K and K⊥ so that `K r_c + K⊥ r_c⊥` is the
//! gradient of α_kij with respect to UAV i's own position (neighbours fixed), which makes the
//! term a gradient descent on `½ k_α (α − α_d)²`. With β_j, β_k the unsigned Fig 5.23 angles
//! between r_ci and the directions to j (on the counter-clockwise side of r_ci) and k (clockwise
//! side):
//! - `K  = sin β_j / e_ij + sin β_k / e_ik` (L7190, as printed; > 0: moving towards C_i opens
//!   the aperture, so an aperture too large pushes i away from C_i);
//! - `K⊥ = cos β_k / e_ik − cos β_j / e_ij`. The printed K⊥ (L7200),
//!   `−(e_cij/e_ci cos(γ_j+β_j)/e_ij + e_cik/e_ci cos(γ_k+β_k)/e_ik)`, reduces with the Fig 5.23
//!   geometry (`e_cij cos(γ_j+β_j) = e_ci cos β_j − e_ij`) to `−(cos β_j/e_ij + cos β_k/e_ik) +
//!   2/e_ci`, which is not zero for a pair symmetric about r_ci although, by symmetry, moving
//!   sideways cannot change α to first order there: the flattened print lost the mirrored
//!   orientation of the k side. Restoring it (the k term changes sign) gives the form above,
//!   which is exactly the gradient component along r_c⊥ (checked against finite differences in
//!   the tests).
//!
//! These functions are pure and allocation-free: the simulation calls them at 40 Hz per UAV.

use super::config::KPerp;
use crate::control::formation::{
    FormationCommand, FormationGains, FormationSpec, NeighbourEstimate, OwnEstimate, OwnReference,
    baseline_law,
};
use crate::math::wrap_pi;
use nalgebra::{Vector2, Vector3};

/// Parameters of the FOV / aperture control (Eqs 5.20–5.21).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ApertureParams {
    /// k_α of Eq 5.21 [m²/(s²·rad)]. Not given by the thesis [chosen: 2.0]. K is ≈ 0.4 1/m for
    /// the 1.5 m square, so an aperture error of 0.1 rad (≈ a neighbour displaced 0.15 m
    /// sideways) gives ≈ 0.09 m/s², the same order as the range term k_p·L_ij·Δe of a 0.15 m
    /// range error with the default k_p = 1.2 and L_ij = ½ — neither term dominates.
    pub k_alpha: f64,
    /// K⊥ variant (default `zero`, as the thesis).
    pub k_perp: KPerp,
    /// Horizontal FOV of the relative sensor θ_h \[deg\] (90° for the simulated camera, L9834).
    pub hfov_deg: f64,
    /// Sensor direction β_s in the body frame \[deg\] (0 = forward: the camera looks ahead).
    pub sensor_dir_deg: f64,
}

impl Default for ApertureParams {
    fn default() -> Self {
        Self {
            k_alpha: 2.0,
            k_perp: KPerp::Zero,
            hfov_deg: 90.0,
            sensor_dir_deg: 0.0,
        }
    }
}

impl ApertureParams {
    /// Sensor direction β_s \[rad\].
    #[inline]
    pub fn sensor_dir(&self) -> f64 {
        self.sensor_dir_deg.to_radians()
    }

    /// Whether a horizontal bearing (in L_i) lies inside the sensor's horizontal FOV.
    #[inline]
    pub fn in_fov(&self, bearing: f64) -> bool {
        wrap_pi(bearing - self.sensor_dir()).abs() <= 0.5 * self.hfov_deg.to_radians()
    }
}

/// Diagnostics of the aperture term for one UAV and one step (for the series table).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ApertureTerm {
    /// The term `k_α (α_d − α)(K r_c + K⊥ r_c⊥)` in L_i [m/s²] (zero when not applicable).
    pub accel_l: Vector2<f64>,
    /// Ids (j, k) of the pair spanning the largest aperture, j counter-clockwise of k.
    pub pair: Option<(usize, usize)>,
    /// Measured aperture α_kij \[rad\].
    pub alpha: f64,
    /// Desired aperture α_kij,d from the formation's desired geometry \[rad\].
    pub alpha_d: f64,
    /// K [1/m].
    pub k: f64,
    /// K⊥ as used (0 for [`KPerp::Zero`]) [1/m].
    pub k_perp: f64,
    /// The proof's K⊥ whatever the variant (for the report) [1/m].
    pub k_perp_proof: f64,
    /// Range e_ci from i to its weighted local centre C_i (5.22) \[m\].
    pub e_c: f64,
}

/// Unsigned angle between two horizontal vectors, in [0, π].
#[inline]
fn angle_between(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    cross(a, b).abs().atan2(a.dot(b))
}

/// z component of a × b.
#[inline]
fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// I_z × v: v turned +90° (counter-clockwise seen from above).
#[inline]
pub fn perp(v: &Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-v.y, v.x)
}

/// The pair of entries of `nbrs` spanning the largest measured horizontal inter-edge aperture:
/// `(a, b, α)` with `a`, `b` indices into `nbrs` ordered so that `nbrs[a]` is counter-clockwise
/// of `nbrs[b]` as seen by i (α ∈ [0, π]). `None` with fewer than two usable neighbours
/// (a neighbour at zero horizontal range has no bearing and is skipped).
pub fn largest_aperture_pair(nbrs: &[NeighbourEstimate]) -> Option<(usize, usize, f64)> {
    let mut best: Option<(usize, usize, f64)> = None;
    for a in 0..nbrs.len() {
        let xa = nbrs[a].rel_pos_l.xy();
        if xa.norm_squared() < 1e-12 {
            continue;
        }
        for (b, nbb) in nbrs.iter().enumerate().skip(a + 1) {
            let xb = nbb.rel_pos_l.xy();
            if xb.norm_squared() < 1e-12 {
                continue;
            }
            let alpha = angle_between(&xa, &xb);
            if best.is_none_or(|(_, _, m)| alpha > m) {
                // Order the pair: the first is counter-clockwise of the second.
                best = Some(if cross(&xb, &xa) >= 0.0 {
                    (a, b, alpha)
                } else {
                    (b, a, alpha)
                });
            }
        }
    }
    best
}

/// Eq 5.20 (MODEL sign): `ω_z,d = k_ψ (bisector(β_ij, β_ik) − β_s)` for the largest-aperture
/// pair, wrapped to (−π, π]; the bisector is the direction of `r_ij + r_ik`, equal to
/// ½(β_ij + β_ik) away from the ±π seam. 5.20 needs a pair; with a single usable neighbour (the
/// others lost, §6.1.1) the UAV falls back to the bearing law 4.11 on that neighbour,
/// `k_ψ (β_ij − β_ij,d)` \[chosen\]: it holds the neighbour where the desired geometry puts it, so
/// a lost neighbour whose position is right is back at *its* desired bearing, inside the FOV,
/// and is re-acquired. (Centring the single neighbour instead — `k_ψ (β_ij − β_s)` — parks a
/// lost neighbour α_d away from the sensor direction: for the Fig 7.13a square α_d = 45° = θ_h/2,
/// exactly the FOV edge, and with the camera it was never re-acquired.) With none, 0. Not
/// saturated (the caller's yaw-rate limit applies).
pub fn fov_yaw_rate(
    p: &ApertureParams,
    kpsi: f64,
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
) -> f64 {
    fov_yaw_rate_for(p, kpsi, spec, i, nbrs, largest_aperture_pair(nbrs))
}

/// [`fov_yaw_rate`] with the largest-aperture pair of `nbrs` already found (`fov_law` needs it
/// for 5.21 too and finds it once).
fn fov_yaw_rate_for(
    p: &ApertureParams,
    kpsi: f64,
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
    pair: Option<(usize, usize, f64)>,
) -> f64 {
    let centre = if let Some((a, b, _)) = pair {
        let s = nbrs[a].rel_pos_l.xy().normalize() + nbrs[b].rel_pos_l.xy().normalize();
        if s.norm_squared() < 1e-18 {
            // Exactly opposite neighbours (α = π): no FOV can hold both; take the CCW side's
            // perpendicular so the choice is at least deterministic.
            let r = nbrs[a].rel_pos_l.xy();
            let q = Vector2::new(r.y, -r.x);
            q.y.atan2(q.x)
        } else {
            s.y.atan2(s.x)
        }
    } else if let Some(nb) = nbrs
        .iter()
        .find(|nb| nb.rel_pos_l.xy().norm_squared() > 1e-12)
    {
        // 4.11 on the one neighbour: the sensor direction goes where it would be if that
        // neighbour sat at its desired bearing.
        let beta = nb.rel_pos_l.y.atan2(nb.rel_pos_l.x);
        return kpsi * wrap_pi(beta - spec.desired_bearing(i, nb.id));
    } else {
        return 0.0;
    };
    kpsi * wrap_pi(centre - p.sensor_dir())
}

/// Desired aperture α_kij,d at i between designed neighbours j and k, from the desired geometry.
#[inline]
pub fn desired_aperture(spec: &FormationSpec, i: usize, j: usize, k: usize) -> f64 {
    angle_between(&spec.desired_rel_l(i, j), &spec.desired_rel_l(i, k))
}

/// The aperture term of Eq 5.21 for UAV `i` from its tracked designed neighbours `nbrs` (weights
/// L_ij set by the caller; they also define C_i, 5.22). Zero (with `pair = None`) when fewer than
/// two neighbours are usable or C_i coincides with i.
pub fn aperture_accel(
    p: &ApertureParams,
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
) -> ApertureTerm {
    aperture_accel_for(p, spec, i, nbrs, largest_aperture_pair(nbrs))
}

/// [`aperture_accel`] with the largest-aperture pair of `nbrs` already found.
fn aperture_accel_for(
    p: &ApertureParams,
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
    pair: Option<(usize, usize, f64)>,
) -> ApertureTerm {
    let Some((a, b, alpha)) = pair else {
        return ApertureTerm::default();
    };
    let (j, k) = (nbrs[a].id, nbrs[b].id);
    let alpha_d = desired_aperture(spec, i, j, k);
    let mut out = ApertureTerm {
        pair: Some((j, k)),
        alpha,
        alpha_d,
        ..Default::default()
    };
    // 5.22: C_i = Σ r_ij L_ij e_ij = Σ L_ij x_ij (horizontal).
    let c = nbrs
        .iter()
        .fold(Vector2::zeros(), |s, nb| s + nb.rel_pos_l.xy() * nb.weight);
    let e_c = c.norm();
    out.e_c = e_c;
    if e_c < 1e-9 {
        return out;
    }
    let rc = c / e_c;
    let rcp = perp(&rc);
    let xj = nbrs[a].rel_pos_l.xy();
    let xk = nbrs[b].rel_pos_l.xy();
    let (ej, ek) = (xj.norm(), xk.norm());
    let (uj, uk) = (xj / ej, xk / ek);
    // Gradient of α = θ_j − θ_k (j counter-clockwise of k) w.r.t. i's position: moving i by d
    // turns the line of sight to j by −(perp(u_j)·d)/e_ij. Projected on r_c and r_c⊥ these are
    // K and K⊥ of the proof in terms of the Fig 5.23 angles (module docs), but valid with signs
    // even if r_c does not lie between j and k.
    let grad = -perp(&uj) / ej + perp(&uk) / ek;
    out.k = grad.dot(&rc);
    out.k_perp_proof = grad.dot(&rcp);
    out.k_perp = match p.k_perp {
        KPerp::Zero => 0.0,
        KPerp::Proof => out.k_perp_proof,
    };
    out.accel_l = (rc * out.k + rcp * out.k_perp) * (p.k_alpha * (alpha_d - alpha));
    out
}

/// The full FOV-constrained law of §7.2.2 for UAV `i`: the baseline Eqs 4.9, 4.10, 4.12, 4.13
/// ([`baseline_law`]) plus the aperture term 5.21, with the yaw law 4.11 replaced by 5.20. The
/// horizontal saturation `g.a_max` applies to the sum (the baseline's own is lifted first).
/// The arguments are the baseline's, with the aperture parameters `p` beside its gains.
pub fn fov_law(
    g: &FormationGains,
    p: &ApertureParams,
    spec: &FormationSpec,
    i: usize,
    own: &OwnEstimate,
    nbrs: &[NeighbourEstimate],
    reference: &OwnReference,
) -> (FormationCommand, ApertureTerm) {
    let g_open = FormationGains {
        a_max: f64::INFINITY,
        ..*g
    };
    let base = baseline_law(&g_open, spec, i, own, nbrs, reference);
    // 5.20 and 5.21 act on the same largest-aperture pair: found once for both.
    let pair = largest_aperture_pair(nbrs);
    let term = aperture_accel_for(p, spec, i, nbrs, pair);
    let mut a_h = base.accel_l.xy() + term.accel_l;
    let n = a_h.norm();
    if n > g.a_max {
        a_h *= g.a_max / n;
    }
    let w = fov_yaw_rate_for(p, g.kpsi, spec, i, nbrs, pair).clamp(-g.yaw_rate_max, g.yaw_rate_max);
    (
        FormationCommand {
            accel_l: Vector3::new(a_h.x, a_h.y, base.accel_l.z),
            yaw_rate: w,
        },
        term,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::config::ControlConfig;
    use crate::control::formation::FormationConfig;
    use crate::math::{rot2, world_to_flying};
    use std::f64::consts::{FRAC_PI_4, PI};

    fn nb(id: usize, x: f64, y: f64, w: f64) -> NeighbourEstimate {
        NeighbourEstimate {
            id,
            rel_pos_l: Vector3::new(x, y, 0.0),
            rel_vel_l: Vector3::zeros(),
            rel_yaw: 0.0,
            weight: w,
        }
    }

    /// The §7.2.1/§7.2.2 square (MODEL §9 reading of Fig 7.13a): side 1.5 m, each UAV senses one
    /// side neighbour and one diagonal one (0-based edges 0–1, 2–3, 0–2, 1–3), headings centring
    /// the sensor (β_s = 0) on both.
    pub(crate) fn fig713_square() -> FormationSpec {
        let mut s = FormationSpec::from_config(&FormationConfig {
            n_uav: 4,
            ..Default::default()
        });
        s.neighbours = vec![vec![1, 2], vec![0, 3], vec![0, 3], vec![1, 2]];
        for i in 0..4 {
            let (j, k) = (s.neighbours[i][0], s.neighbours[i][1]);
            let d = (s.pos_f[j] - s.pos_f[i]).normalize() + (s.pos_f[k] - s.pos_f[i]).normalize();
            s.yaw_f[i] = d.y.atan2(d.x);
        }
        s
    }

    #[test]
    fn fig713_square_is_centred_and_inside_the_fov() {
        let s = fig713_square();
        let p = ApertureParams::default();
        for i in 0..4 {
            let (j, k) = (s.neighbours[i][0], s.neighbours[i][1]);
            let (bj, bk) = (s.desired_bearing(i, j), s.desired_bearing(i, k));
            assert!((bj + bk).abs() < 1e-12, "centred: {bj} {bk}");
            assert!((desired_aperture(&s, i, j, k) - FRAC_PI_4).abs() < 1e-12);
            assert!(p.in_fov(bj) && p.in_fov(bk));
        }
    }

    #[test]
    fn largest_pair_is_the_outermost_one() {
        // Three neighbours at bearings +30°, −5°, −40°: the outermost pair is (+30°, −40°).
        let d = |deg: f64, id| {
            let (s, c) = deg.to_radians().sin_cos();
            nb(id, 2.0 * c, 2.0 * s, 1.0 / 3.0)
        };
        let nbrs = [d(-5.0, 7), d(30.0, 8), d(-40.0, 9)];
        let (a, b, alpha) = largest_aperture_pair(&nbrs).unwrap();
        assert_eq!((nbrs[a].id, nbrs[b].id), (8, 9), "CCW first");
        assert!((alpha - 70f64.to_radians()).abs() < 1e-12);
        assert!(largest_aperture_pair(&nbrs[..1]).is_none());
        // Across the ±π seam the unsigned angle is still the small one.
        let back = [d(170.0, 1), d(-170.0, 2)];
        let (a, b, alpha) = largest_aperture_pair(&back).unwrap();
        assert!((alpha - 20f64.to_radians()).abs() < 1e-12);
        assert_eq!((back[a].id, back[b].id), (2, 1), "−170° is CCW of 170°");
    }

    #[test]
    fn sign_yaw_law_centres_the_sensor() {
        // Pair at +40° and +10°: bisector +25° > β_s = 0 → turn left (ω > 0), which reduces both
        // bearings (dβ/dt = −ψ̇) towards symmetry.
        let p = ApertureParams::default();
        let d = |deg: f64, id| {
            let (s, c) = deg.to_radians().sin_cos();
            nb(id, 1.5 * c, 1.5 * s, 0.5)
        };
        let sq = fig713_square();
        let w = fov_yaw_rate(&p, 1.0, &sq, 0, &[d(40.0, 1), d(10.0, 2)]);
        assert!((w - 25f64.to_radians()).abs() < 1e-12, "{w}");
        let w = fov_yaw_rate(&p, 1.0, &sq, 0, &[d(-40.0, 1), d(-10.0, 2)]);
        assert!(w < 0.0);
        // Symmetric pair: no command. Seam: pair behind at ±170° with a rear sensor (β_s = π).
        assert!(fov_yaw_rate(&p, 1.0, &sq, 0, &[d(22.5, 1), d(-22.5, 2)]).abs() < 1e-12);
        let rear = ApertureParams {
            sensor_dir_deg: 180.0,
            ..p.clone()
        };
        let w = fov_yaw_rate(&rear, 1.0, &sq, 0, &[d(170.0, 1), d(-160.0, 2)]);
        assert!((w - 5f64.to_radians()).abs() < 1e-12, "{w}");
        // One neighbour left: 4.11 holds it at its desired bearing (UAV 0 of the square sees its
        // side neighbour 1 at −22.5° and the diagonal 2 at +22.5°), not in the FOV centre.
        let b1 = sq.desired_bearing(0, 1);
        assert!((b1 + 22.5f64.to_radians()).abs() < 1e-12);
        assert!(
            (fov_yaw_rate(&p, 2.0, &sq, 0, &[d(20.0, 1)]) - 2.0 * (20f64.to_radians() - b1)).abs()
                < 1e-12
        );
        assert!(fov_yaw_rate(&p, 2.0, &sq, 0, &[d(-22.5, 1)]).abs() < 1e-12);
        assert_eq!(fov_yaw_rate(&p, 1.0, &sq, 0, &[]), 0.0);
        // Closed loop: integrating ψ under the law centres a static pair.
        let (mut psi, dt) = (0.0f64, 0.025);
        let world = [Vector2::new(1.0, 1.2), Vector2::new(1.6, 0.1)];
        for _ in 0..400 {
            let nbrs: Vec<_> = world
                .iter()
                .enumerate()
                .map(|(id, x)| {
                    let l = rot2(-psi, x);
                    nb(id, l.x, l.y, 0.5)
                })
                .collect();
            psi += fov_yaw_rate(&p, 1.0, &sq, 0, &nbrs) * dt;
        }
        let b: Vec<f64> = world
            .iter()
            .map(|x| wrap_pi(x.y.atan2(x.x) - psi))
            .collect();
        assert!((b[0] + b[1]).abs() < 1e-3, "{b:?}");
    }

    /// α at i = origin between fixed neighbours j and k.
    fn alpha_at(xi: Vector2<f64>, xj: Vector2<f64>, xk: Vector2<f64>) -> f64 {
        angle_between(&(xj - xi), &(xk - xi))
    }

    #[test]
    fn k_and_k_perp_are_the_gradient_of_the_aperture() {
        // Asymmetric pair (side neighbour at 1.5 m, diagonal at 2.12 m, 45° apart, as in the
        // square) and a generic one; weights 1/2.
        for (xj, xk) in [
            (
                rot2(22.5f64.to_radians(), &Vector2::new(1.5, 0.0)),
                rot2(-22.5f64.to_radians(), &Vector2::new(1.5 * 2f64.sqrt(), 0.0)),
            ),
            (Vector2::new(1.0, 1.3), Vector2::new(2.2, -0.4)),
        ] {
            let nbrs = [nb(1, xj.x, xj.y, 0.5), nb(2, xk.x, xk.y, 0.5)];
            let p = ApertureParams {
                k_perp: KPerp::Proof,
                ..Default::default()
            };
            let spec = fig713_square();
            let t = aperture_accel(&p, &spec, 0, &nbrs);
            let c = (xj + xk) * 0.5;
            let rc = c.normalize();
            let h = 1e-6;
            let fd =
                |d: Vector2<f64>| (alpha_at(d * h, xj, xk) - alpha_at(-d * h, xj, xk)) / (2.0 * h);
            assert!((t.k - fd(rc)).abs() < 1e-6, "K {} vs {}", t.k, fd(rc));
            assert!(
                (t.k_perp - fd(perp(&rc))).abs() < 1e-6,
                "K⊥ {} vs {}",
                t.k_perp,
                fd(perp(&rc))
            );
            // The printed radial gain in terms of the Fig 5.23 angles.
            let (bj, bk) = (angle_between(&rc, &xj), angle_between(&rc, &xk));
            assert!((t.k - (bj.sin() / xj.norm() + bk.sin() / xk.norm())).abs() < 1e-12);
            assert!(t.k > 0.0);
        }
        // A pair symmetric about r_c: sideways motion cannot change α to first order.
        let nbrs = [nb(1, 1.5, 0.6, 0.5), nb(2, 1.5, -0.6, 0.5)];
        let t = aperture_accel(
            &ApertureParams {
                k_perp: KPerp::Proof,
                ..Default::default()
            },
            &fig713_square(),
            0,
            &nbrs,
        );
        assert!(t.k_perp.abs() < 1e-12);
    }

    #[test]
    fn sign_aperture_too_large_is_reduced_too_small_is_enlarged() {
        // UAV 0 of the square with its neighbours fixed; start closer to / further from them so
        // that α is larger / smaller than desired, and let only the aperture term (plus damping)
        // move a point mass: α must approach α_d and never be pushed further away.
        let s = fig713_square();
        for k_perp in [KPerp::Zero, KPerp::Proof] {
            let p = ApertureParams {
                k_perp,
                ..Default::default()
            };
            for shift in [0.4, -0.4] {
                let xj = s.desired_rel_l(0, 1);
                let xk = s.desired_rel_l(0, 2);
                let c = (xj + xk) * 0.5;
                // Own position moved towards (+) or away from (−) the local centre.
                let mut xi = c.normalize() * shift;
                let mut v = Vector2::zeros();
                let a0 = alpha_at(xi, xj, xk);
                let ad = FRAC_PI_4;
                assert!(if shift > 0.0 { a0 > ad } else { a0 < ad });
                let mut prev = (a0 - ad).abs();
                for _ in 0..2000 {
                    let nbrs = [
                        nb(1, xj.x - xi.x, xj.y - xi.y, 0.5),
                        nb(2, xk.x - xi.x, xk.y - xi.y, 0.5),
                    ];
                    let t = aperture_accel(&p, &s, 0, &nbrs);
                    assert!((t.alpha_d - ad).abs() < 1e-12);
                    v += (t.accel_l - v * 2.0) * 0.025;
                    xi += v * 0.025;
                    let err = (alpha_at(xi, xj, xk) - ad).abs();
                    assert!(
                        err <= prev + 1e-9,
                        "{k_perp:?} {shift}: pushed further away"
                    );
                    prev = err;
                }
                assert!(prev < 1e-3, "{k_perp:?} shift {shift}: α error {prev}");
            }
        }
    }

    #[test]
    fn sign_one_perturbed_neighbour_is_corrected() {
        // The full law on UAV 0 of the square: neighbour 1 (side) displaced outwards across the
        // line of sight opens the aperture; the combined command must reduce the aperture error
        // to first order (∇α · a < 0 when α > α_d) and keep the range term's sign.
        let s = fig713_square();
        let g = FormationGains::from_config(&ControlConfig::default());
        let p = ApertureParams::default();
        let own = OwnEstimate {
            z_m: 1.0,
            vel_l: Vector3::zeros(),
        };
        let xj = s.desired_rel_l(0, 1);
        let xk = s.desired_rel_l(0, 2);
        let xj2 = xj - perp(&xj.normalize()) * 0.2; // j is the CW one: further CW opens α
        let hold = OwnReference {
            z_m: 1.0,
            vel_l: Vector3::zeros(),
        };
        let nbrs = [nb(1, xj2.x, xj2.y, 0.5), nb(2, xk.x, xk.y, 0.5)];
        let (cmd, t) = fov_law(&g, &p, &s, 0, &own, &nbrs, &hold);
        assert!(t.alpha > t.alpha_d);
        let h = 1e-6;
        let grad = Vector2::new(
            (alpha_at(Vector2::new(h, 0.0), xj2, xk) - alpha_at(Vector2::new(-h, 0.0), xj2, xk))
                / (2.0 * h),
            (alpha_at(Vector2::new(0.0, h), xj2, xk) - alpha_at(Vector2::new(0.0, -h), xj2, xk))
                / (2.0 * h),
        );
        assert!(t.accel_l.dot(&grad) < 0.0, "aperture term closes α");
        // Yaw: the pair's bisector moved right, so i turns right.
        assert!(cmd.yaw_rate < 0.0);
        // At the desired geometry nothing moves.
        let nbrs = [nb(1, xj.x, xj.y, 0.5), nb(2, xk.x, xk.y, 0.5)];
        let (cmd, t) = fov_law(&g, &p, &s, 0, &own, &nbrs, &hold);
        assert!(cmd.accel_l.norm() < 1e-9 && cmd.yaw_rate.abs() < 1e-9 && t.accel_l.norm() < 1e-12);
    }

    /// Outcome of [`square_closed_loop`].
    #[derive(Debug)]
    struct LoopStats {
        /// M1 over all six square pairs at the end [m].
        m1_end: f64,
        /// Max of M1 over the last 10 s [m].
        m1_tail: f64,
        /// Worst |β_ij − β_s| seen over the run [rad].
        worst_bearing: f64,
        /// Whether any designed neighbour ever left the FOV.
        lost: bool,
        /// Max |α − α_d| over the UAVs at the end [rad].
        alpha_err: f64,
        /// Last time M1 was above 1 cm / 1 mm [s].
        settle_1cm: f64,
        settle_1mm: f64,
    }

    /// Point-mass closed loop of the §7.2.2 case: double integrators in the horizontal plane, a
    /// yaw integrator, every designed neighbour measured exactly (relative position and velocity
    /// in L_i) while inside the FOV; outside it the link is dropped and the weights renormalised
    /// (§6.1.1). `aperture = None` is the §7.2.1 baseline (4.11 yaw law, no aperture term).
    fn square_closed_loop(aperture: Option<KPerp>, t_end: f64) -> LoopStats {
        square_closed_loop_lf(aperture, t_end, None)
    }

    /// As [`square_closed_loop`], with an optional leader move: `(t0, t1, v)` commands the leader
    /// (UAV 0) with `v_h,d = v` in its flying frame between t0 and t1 (a `vgoto`, §7.2.1).
    /// `LoopStats::m1_tail` then holds the peak M1 during and after the move.
    fn square_closed_loop_lf(
        aperture: Option<KPerp>,
        t_end: f64,
        leader_move: Option<(f64, f64, Vector2<f64>)>,
    ) -> LoopStats {
        let s = fig713_square();
        let g = FormationGains::from_config(&ControlConfig::default());
        let dt = 0.025;
        // A deterministic perturbation (≈ 0.2 m, ≈ 8°), inside the initial FOV margins.
        let off = [
            Vector2::new(0.15, -0.12),
            Vector2::new(-0.10, 0.18),
            Vector2::new(0.05, 0.20),
            Vector2::new(-0.18, -0.08),
        ];
        let dpsi = [0.10, -0.12, 0.06, -0.08];
        let mut x: Vec<Vector2<f64>> = (0..4).map(|i| s.pos_f[i] + off[i]).collect();
        let mut v = [Vector2::zeros(); 4];
        let mut psi: Vec<f64> = (0..4).map(|i| s.yaw_f[i] + dpsi[i]).collect();
        let p = ApertureParams {
            k_perp: aperture.unwrap_or_default(),
            ..Default::default()
        };
        let fov = 0.5 * p.hfov_deg.to_radians();
        let steps = (t_end / dt) as usize;
        let mut st = LoopStats {
            m1_end: 0.0,
            m1_tail: 0.0,
            worst_bearing: 0.0,
            lost: false,
            alpha_err: 0.0,
            settle_1cm: 0.0,
            settle_1mm: 0.0,
        };
        let m1 = |x: &[Vector2<f64>]| {
            let mut m = 0.0f64;
            for i in 0..4 {
                for j in (i + 1)..4 {
                    m = m.max(((x[j] - x[i]).norm() - s.desired_range(i, j)).abs());
                }
            }
            m
        };
        for step in 0..steps {
            let t = step as f64 * dt;
            let mut acc = [Vector2::zeros(); 4];
            let mut w = [0.0; 4];
            st.alpha_err = 0.0f64;
            for i in 0..4 {
                let mut nbrs = [nb(0, 0.0, 0.0, 0.0); 2];
                let mut n = 0;
                for &j in &s.neighbours[i] {
                    let d = x[j] - x[i];
                    let rel = world_to_flying(psi[i], &Vector3::new(d.x, d.y, 0.0));
                    let b = wrap_pi(rel.y.atan2(rel.x) - p.sensor_dir()).abs();
                    st.worst_bearing = st.worst_bearing.max(b);
                    if b > fov {
                        st.lost = true;
                        continue;
                    }
                    let dv = v[j] - v[i];
                    nbrs[n] = NeighbourEstimate {
                        id: j,
                        rel_pos_l: rel,
                        rel_vel_l: world_to_flying(psi[i], &Vector3::new(dv.x, dv.y, 0.0)),
                        rel_yaw: wrap_pi(psi[j] - psi[i]),
                        weight: 0.0,
                    };
                    n += 1;
                }
                for nb in nbrs.iter_mut().take(n) {
                    nb.weight = 1.0 / n as f64;
                }
                let own = OwnEstimate {
                    z_m: 1.0,
                    vel_l: world_to_flying(psi[i], &Vector3::new(v[i].x, v[i].y, 0.0)),
                };
                let reference = OwnReference {
                    z_m: 1.0,
                    vel_l: match leader_move {
                        Some((t0, t1, vl)) if i == 0 && t >= t0 && t < t1 => {
                            Vector3::new(vl.x, vl.y, 0.0)
                        }
                        _ => Vector3::zeros(),
                    },
                };
                let (cmd, term) = if aperture.is_some() {
                    fov_law(&g, &p, &s, i, &own, &nbrs[..n], &reference)
                } else {
                    // §7.2.1 keeps the bearing law 4.11; with the headings of Fig 7.13c it
                    // centres the camera too.
                    let c = baseline_law(&g, &s, i, &own, &nbrs[..n], &reference);
                    (c, aperture_accel(&p, &s, i, &nbrs[..n]))
                };
                st.alpha_err = st.alpha_err.max((term.alpha - term.alpha_d).abs());
                acc[i] = rot2(psi[i], &cmd.accel_l.xy());
                w[i] = cmd.yaw_rate;
            }
            for i in 0..4 {
                v[i] += acc[i] * dt;
                x[i] += v[i] * dt;
                psi[i] = wrap_pi(psi[i] + w[i] * dt);
            }
            let m = m1(&x);
            if m > 1e-2 {
                st.settle_1cm = t + dt;
            }
            if m > 1e-3 {
                st.settle_1mm = t + dt;
            }
            let tail_from = leader_move.map_or(t_end - 10.0, |(t0, _, _)| t0);
            if t > tail_from {
                st.m1_tail = st.m1_tail.max(m);
            }
            st.m1_end = m;
        }
        st
    }

    #[test]
    fn s722_point_mass_square_converges_only_with_the_aperture_term() {
        // 150 s of 40 Hz point-mass steps for 4 UAVs: a few ms.
        let t_end = 150.0;
        let zero = square_closed_loop(Some(KPerp::Zero), t_end);
        let proof = square_closed_loop(Some(KPerp::Proof), t_end);
        let none = square_closed_loop(None, t_end);
        eprintln!("K⊥ = 0: {zero:?}\nK⊥ = proof: {proof:?}\nno aperture term: {none:?}");
        // With the aperture term every side of the square converges (G_F becomes rigid), the
        // apertures reach their desired 45°, and no neighbour leaves the 90° FOV.
        for st in [&zero, &proof] {
            assert!(st.m1_tail < 1e-3, "{st:?}");
            assert!(st.alpha_err < 1e-3, "{st:?}");
            assert!(!st.lost && st.worst_bearing < PI / 4.0, "{st:?}");
        }
        // K⊥ = 0 settles faster here than the full gradient (documented numbers in the report).
        assert!(zero.settle_1mm < 60.0 && proof.settle_1mm < 150.0);
        // Without it the four designed ranges converge but the flex of the designed 4-cycle
        // 0–1–3–2 stays: the undesigned sides keep a 15 cm error.
        assert!(none.m1_end > 0.1, "{none:?}");
        assert!(
            (none.m1_end - none.m1_tail).abs() < 1e-3,
            "static, not converging: {none:?}"
        );
    }

    #[test]
    fn s722_point_mass_leader_move_reconverges() {
        // From the converged square (first 40 s), the leader flies 4 s at 0.5 m/s along its
        // flying-frame y axis (sideways, the direction the thesis found worst) and stops.
        let mv = Some((40.0, 44.0, Vector2::new(0.0, 0.5)));
        let with = square_closed_loop_lf(Some(KPerp::Zero), 120.0, mv);
        let proof = square_closed_loop_lf(Some(KPerp::Proof), 200.0, mv);
        let none = square_closed_loop_lf(None, 120.0, mv);
        eprintln!("leader move, K⊥ = 0: {with:?}\nK⊥ = proof: {proof:?}\nno aperture: {none:?}");
        assert!(with.m1_end < 1e-3 && proof.m1_end < 5e-3, "back in shape");
        assert!(!with.lost && !proof.lost);
        // Without the aperture term the move leaves the square flexed (8 cm here).
        assert!(none.m1_end > 0.05);
    }
}
