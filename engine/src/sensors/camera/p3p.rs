//! Perspective-three-point (P3P) pose from three 2-D/3-D correspondences, the solver of the
//! marker extraction (§5.1.1.1, L4384; the thesis uses Kneip et al. 2011, ref \[62\]). Implemented
//! here in the equivalent closed form of Grunert (1841) as reviewed by Haralick et al. (1994):
//! the three distances s_k along the bearing rays obey the law of cosines
//!
//! `s1² + s2² − 2 s1 s2 cos α = a²`, `s0² + s2² − 2 s0 s2 cos β = b²`, `s0² + s1² − 2 s0 s1 cos γ = c²`,
//!
//! and with `u = s1/s0`, `v = s2/s0` eliminating u gives a quartic in v (built here by polynomial
//! arithmetic rather than from printed coefficients). Each positive root gives the three camera-frame
//! points; the rotation follows from two orthonormal triads and the translation from the centroids.
//! Up to four solutions; the caller disambiguates with a fourth point (§5.1.1.1).
//!
//! Degenerate inputs (collinear world points, rays in one plane — the camera in the plane of the
//! three points — or coincident rays) are rejected with an error instead of returning garbage.

use nalgebra::{Matrix3, Vector3};

/// A rigid pose mapping marker (world) coordinates into camera coordinates: `x_c = r·x_m + t`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    /// Rotation marker → camera.
    pub r: Matrix3<f64>,
    /// Marker origin in the camera frame \[m\].
    pub t: Vector3<f64>,
}

impl Pose {
    /// The identity pose.
    pub const IDENTITY: Pose = Pose {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        t: Vector3::new(0.0, 0.0, 0.0),
    };

    /// Maps a marker-frame point into the camera frame.
    #[inline]
    pub fn apply(&self, x_m: &Vector3<f64>) -> Vector3<f64> {
        self.r * x_m + self.t
    }
}

/// Up to four P3P solutions, stored inline (no allocation).
#[derive(Clone, Copy, Debug)]
pub struct Solutions {
    n: usize,
    poses: [Pose; 4],
}

impl Solutions {
    /// The solutions found.
    #[inline]
    pub fn as_slice(&self) -> &[Pose] {
        &self.poses[..self.n]
    }
}

/// Why a P3P problem was not solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Degenerate {
    /// The three world points are (nearly) collinear or coincident.
    CollinearPoints,
    /// The three bearing rays lie (nearly) in one plane: the image points are collinear, which
    /// happens when the camera lies in the plane of the three points.
    CoplanarRays,
}

/// Relative tolerance on the normalised triple product of the rays, and on the normalised area
/// of the world triangle. Below it the problem is ill-posed: a pixel of noise moves the solution
/// by a large fraction of the range.
const DEGENERACY_TOL: f64 = 1e-6;

/// Solves P3P for world points `p` and unit bearing vectors `f` (camera frame, need not be
/// exactly unit). Returns every real solution with positive depths.
pub fn solve(p: &[Vector3<f64>; 3], f: &[Vector3<f64>; 3]) -> Result<Solutions, Degenerate> {
    let c = (p[0] - p[1]).norm();
    let b = (p[0] - p[2]).norm();
    let a = (p[1] - p[2]).norm();
    let scale = a.max(b).max(c);
    let area2 = (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
    if !(scale > 0.0) || area2 < DEGENERACY_TOL * scale * scale {
        return Err(Degenerate::CollinearPoints);
    }
    let f = [f[0].normalize(), f[1].normalize(), f[2].normalize()];
    // Coplanarity measured relative to the spread of the rays, so that a small, distant marker
    // (rays a degree apart) is not mistaken for a degenerate one.
    let n01 = f[0].cross(&f[1]);
    let spread = (f[2] - f[0]).norm().max((f[2] - f[1]).norm());
    if n01.norm() < 1e-12 || f[2].dot(&n01).abs() < DEGENERACY_TOL * n01.norm() * spread {
        return Err(Degenerate::CoplanarRays);
    }
    // 1 − cos of the ray angles from chord lengths (2 sin²(θ/2)), so that nothing cancels when
    // the marker subtends a few degrees (the normal case: 0.28 m at 3 m).
    let da = 0.5 * (f[1] - f[2]).norm_squared();
    let db = 0.5 * (f[0] - f[2]).norm_squared();
    let dg = 0.5 * (f[0] - f[1]).norm_squared();
    let ca = 1.0 - da;
    let (a2, b2, c2) = (a * a, b * b, c * c);
    let m = (a2 - c2) / b2;
    let k = c2 / b2;
    // Unknown w = v − 1 (the roots cluster around v = 1 for small markers). Polynomials in w,
    // lowest degree first: Q = 1 + v² − 2v cos β, u = N/D with
    // N = −w(w + 2) + m Q, D = 2(cos γ − v cos α). Eq (i) multiplied by D² reads
    // (N − D)² + 2(1 − cos γ) N D − k Q D² = 0, every term of order θ⁴ for rays θ apart.
    let q_poly = [2.0 * db, 2.0 * db, 1.0];
    let n_poly = [2.0 * m * db, -2.0 + 2.0 * m * db, m - 1.0];
    let d_poly = [2.0 * (da - dg), -2.0 * ca];
    let nmd = [2.0 * m * db - 2.0 * (da - dg), 2.0 * (m * db - da), m - 1.0];
    let nmd2 = mul3x3(&nmd, &nmd);
    let nd = mul3x2(&n_poly, &d_poly);
    let d2 = [
        d_poly[0] * d_poly[0],
        2.0 * d_poly[0] * d_poly[1],
        d_poly[1] * d_poly[1],
    ];
    let qd2 = mul3x3(&q_poly, &d2);
    let mut quartic = [0.0; 5];
    for i in 0..5 {
        quartic[i] = nmd2[i] - k * qd2[i] + 2.0 * dg * if i < 4 { nd[i] } else { 0.0 };
    }
    // Scale w so the coefficients are comparable (roots are of the order of the ray angles).
    let ws = (da.max(db).max(dg)).sqrt().max(1e-300);
    let mut scaled = quartic;
    let mut sk = 1.0;
    for c in scaled.iter_mut() {
        *c *= sk;
        sk *= ws;
    }
    let mut roots = [0.0; 4];
    let nr = real_roots_quartic(&scaled, &mut roots);
    for r in &mut roots[..nr] {
        *r *= ws;
    }
    let mut out = Solutions {
        n: 0,
        poses: [Pose::IDENTITY; 4],
    };
    for &w in &roots[..nr] {
        let v = 1.0 + w;
        if !(v > 0.0) {
            continue;
        }
        let d = d_poly[0] + w * d_poly[1];
        if d.abs() < 1e-300 {
            continue;
        }
        let u = (n_poly[0] + w * (n_poly[1] + w * n_poly[2])) / d;
        let q = q_poly[0] + w * (q_poly[1] + w * q_poly[2]);
        if !(u > 0.0) || !(q > 0.0) {
            continue;
        }
        let s0 = b / q.sqrt();
        let x = [f[0] * s0, f[1] * (u * s0), f[2] * (v * s0)];
        // Reject spurious roots (polishing failures): all three side lengths must be reproduced.
        let err = ((x[1] - x[2]).norm() - a).abs()
            + ((x[0] - x[2]).norm() - b).abs()
            + ((x[0] - x[1]).norm() - c).abs();
        if !(err < 1e-6 * scale) {
            continue;
        }
        let Some(pose) = absolute_orientation(p, &x) else {
            continue;
        };
        // Keep distinct solutions only (a double root would be reported twice).
        let dup = out.poses[..out.n]
            .iter()
            .any(|q| (q.t - pose.t).norm() < 1e-9 * scale && (q.r - pose.r).norm() < 1e-9);
        if !dup && out.n < 4 {
            out.poses[out.n] = pose;
            out.n += 1;
        }
    }
    Ok(out)
}

/// The rigid transform taking three world points onto three camera points (exact for
/// congruent triangles): rotation from two orthonormal triads, translation from the centroids.
fn absolute_orientation(p: &[Vector3<f64>; 3], x: &[Vector3<f64>; 3]) -> Option<Pose> {
    let triad = |q: &[Vector3<f64>; 3]| -> Option<Matrix3<f64>> {
        let e1 = (q[1] - q[0]).try_normalize(1e-15)?;
        let e3 = e1.cross(&(q[2] - q[0])).try_normalize(1e-15)?;
        let e2 = e3.cross(&e1);
        Some(Matrix3::from_columns(&[e1, e2, e3]))
    };
    let mw = triad(p)?;
    let mc = triad(x)?;
    let r = mc * mw.transpose();
    let cp = (p[0] + p[1] + p[2]) / 3.0;
    let cx = (x[0] + x[1] + x[2]) / 3.0;
    Some(Pose { r, t: cx - r * cp })
}

fn mul3x3(a: &[f64; 3], b: &[f64; 3]) -> [f64; 5] {
    let mut r = [0.0; 5];
    for i in 0..3 {
        for j in 0..3 {
            r[i + j] += a[i] * b[j];
        }
    }
    r
}

fn mul3x2(a: &[f64; 3], b: &[f64; 2]) -> [f64; 4] {
    let mut r = [0.0; 4];
    for i in 0..3 {
        for j in 0..2 {
            r[i + j] += a[i] * b[j];
        }
    }
    r
}

#[inline]
fn eval(c: &[f64], x: f64) -> (f64, f64) {
    // Horner for value and derivative; c lowest degree first.
    let mut p = 0.0;
    let mut dp = 0.0;
    for &ci in c.iter().rev() {
        dp = dp * x + p;
        p = p * x + ci;
    }
    (p, dp)
}

/// The root of `c` in `[lo, hi]`, where `c` changes sign: Newton steps safeguarded by bisection,
/// to full precision.
fn bracketed_root(c: &[f64], mut lo: f64, mut hi: f64) -> f64 {
    let (mut plo, _) = eval(c, lo);
    let mut x = 0.5 * (lo + hi);
    for _ in 0..200 {
        let (p, dp) = eval(c, x);
        if p == 0.0 {
            return x;
        }
        // Keep the bracket.
        if (p < 0.0) == (plo < 0.0) {
            lo = x;
            plo = p;
        } else {
            hi = x;
        }
        let newton = x - p / dp;
        let next = if dp != 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if (next - x).abs() <= 1e-16 * x.abs().max(1e-300)
            || hi - lo <= 4.0 * f64::EPSILON * x.abs()
        {
            return next;
        }
        x = next;
    }
    x
}

/// Real roots of the polynomial `c` (lowest degree first, degree ≤ 4), in increasing order.
/// Degrees 3 and 4 bracket each root between consecutive critical points (the roots of the
/// derivative, found recursively) and the Cauchy bound, then refine it; this stays accurate
/// when the leading coefficient is small or the roots are far apart, where Ferrari's formulas
/// lose digits. A root at a critical point (double root) is kept when the polynomial vanishes
/// there to rounding.
fn real_roots(c: &[f64], out: &mut [f64; 4]) -> usize {
    let scale = c.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if scale == 0.0 {
        return 0;
    }
    // Effective degree.
    let mut deg = c.len() - 1;
    while deg > 0 && c[deg].abs() <= 1e-14 * scale {
        deg -= 1;
    }
    let c = &c[..=deg];
    match deg {
        0 => 0,
        1 => {
            out[0] = -c[0] / c[1];
            1
        }
        2 => {
            let disc = c[1] * c[1] - 4.0 * c[2] * c[0];
            if disc < -1e-15 * (c[1] * c[1]).max((4.0 * c[2] * c[0]).abs()) {
                return 0;
            }
            let sd = disc.max(0.0).sqrt();
            let q = -0.5 * (c[1] + if c[1] >= 0.0 { sd } else { -sd });
            if q == 0.0 {
                out[0] = 0.0;
                return 1;
            }
            let (r1, r2) = (q / c[2], c[0] / q);
            out[0] = r1.min(r2);
            out[1] = r1.max(r2);
            if sd == 0.0 { 1 } else { 2 }
        }
        _ => {
            let mut dc = [0.0; 4];
            for k in 1..=deg {
                dc[k - 1] = k as f64 * c[k];
            }
            let mut crit = [0.0; 4];
            let nc = real_roots(&dc[..deg], &mut crit);
            let bound = 1.0
                + c[..deg]
                    .iter()
                    .fold(0.0f64, |m, x| m.max((x / c[deg]).abs()));
            let mut n = 0;
            let mut lo = -bound;
            let mut plo = eval(c, lo).0;
            for k in 0..=nc {
                let hi = if k < nc {
                    crit[k].clamp(-bound, bound)
                } else {
                    bound
                };
                let phi = eval(c, hi).0;
                if (plo < 0.0) != (phi < 0.0) && plo != 0.0 && phi != 0.0 && n < 4 {
                    out[n] = bracketed_root(c, lo, hi);
                    n += 1;
                }
                if k < nc && n < 4 {
                    // Tangent (double) root at the critical point.
                    let tol = 1e-13
                        * c.iter()
                            .enumerate()
                            .fold(0.0, |s, (i, x)| s + (x * hi.powi(i as i32)).abs());
                    if phi.abs() <= tol
                        && (n == 0 || (out[n - 1] - hi).abs() > 1e-12 * (1.0 + hi.abs()))
                    {
                        out[n] = hi;
                        n += 1;
                    }
                }
                lo = hi;
                plo = phi;
            }
            n
        }
    }
}

/// Real roots of `c[0] + c[1] x + … + c[4] x⁴`.
pub fn real_roots_quartic(c: &[f64; 5], out: &mut [f64; 4]) -> usize {
    real_roots(c, out)
}

/// Real roots of `c[0] + c[1] x + c[2] x² + c[3] x³`.
pub fn real_roots_cubic(c: &[f64; 4], out: &mut [f64; 3]) -> usize {
    let mut r = [0.0; 4];
    let n = real_roots(c, &mut r);
    out[..n.min(3)].copy_from_slice(&r[..n.min(3)]);
    n.min(3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};
    use nalgebra::{Rotation3, Unit};
    use rand::RngExt;

    fn rand_unit<R: rand::Rng>(rng: &mut R) -> Vector3<f64> {
        loop {
            let v = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            if v.norm() > 0.1 && v.norm() <= 1.0 {
                return v.normalize();
            }
        }
    }

    #[test]
    fn polynomial_roots() {
        // (x−1)(x+2)(x−3)(x−0.5) = x⁴ − 2.5x³ − 4x² + 8.5x − 3
        let mut r = [0.0; 4];
        let n = real_roots_quartic(&[-3.0, 8.5, -4.0, -2.5, 1.0], &mut r);
        let mut v = r[..n].to_vec();
        v.sort_by(f64::total_cmp);
        assert_eq!(n, 4);
        for (a, b) in v.iter().zip([-2.0, 0.5, 1.0, 3.0]) {
            assert!((a - b).abs() < 1e-10, "{v:?}");
        }
        // x⁴ + 1 has no real roots.
        assert_eq!(real_roots_quartic(&[1.0, 0.0, 0.0, 0.0, 1.0], &mut r), 0);
        let mut r3 = [0.0; 3];
        let n = real_roots_cubic(&[-6.0, 11.0, -6.0, 1.0], &mut r3);
        let mut v = r3[..n].to_vec();
        v.sort_by(f64::total_cmp);
        assert!(n == 3 && (v[0] - 1.0).abs() < 1e-10 && (v[2] - 3.0).abs() < 1e-10);
    }

    /// Random marker triangles (sides 5 cm … 1 m) seen from random poses at 0.3–6 m: the true
    /// pose is always among the solutions to < 1e-6, and every solution reproduces the rays.
    #[test]
    fn exact_correspondences_recover_the_true_pose() {
        let mut rng = stream(5, 0, Purpose::World);
        let (mut worst, mut cases, mut sols, mut rejected) = (0.0f64, 0, 0usize, 0);
        while cases < 5000 {
            let size = rng.random_range(0.05..1.0);
            let p: [Vector3<f64>; 3] = std::array::from_fn(|_| rand_unit(&mut rng) * size);
            let axis = Unit::new_normalize(rand_unit(&mut rng));
            let r = *Rotation3::from_axis_angle(&axis, rng.random_range(-3.1..3.1)).matrix();
            let dir = Vector3::new(
                1.0,
                rng.random_range(-0.8..0.8),
                rng.random_range(-0.6..0.6),
            );
            let t = dir.normalize() * rng.random_range(0.3..6.0);
            let x: [Vector3<f64>; 3] = std::array::from_fn(|k| r * p[k] + t);
            if x.iter().any(|v| v.x < 0.05) {
                continue;
            }
            let f: [Vector3<f64>; 3] = std::array::from_fn(|k| x[k].normalize());
            let s = match solve(&p, &f) {
                Ok(s) => s,
                // A random draw can be nearly degenerate; those are counted, not hidden.
                Err(_) => {
                    let area = (p[1] - p[0]).cross(&(p[2] - p[0])).norm() / (size * size);
                    let n = f[0].cross(&f[1]);
                    let trip = f[2].dot(&n).abs() / (n.norm() * (f[2] - f[0]).norm());
                    assert!(area < 1e-5 || trip < 1e-5, "rejected a good case");
                    rejected += 1;
                    continue;
                }
            };
            cases += 1;
            sols += s.as_slice().len();
            let err = s
                .as_slice()
                .iter()
                .map(|q| (q.r - r).norm() + (q.t - t).norm() / t.norm())
                .fold(f64::INFINITY, f64::min);
            worst = worst.max(err);
            assert!(err < 1e-6, "case {cases}: error {err:e}, {} solutions", s.n);
            for q in s.as_slice() {
                assert!((q.r.determinant() - 1.0).abs() < 1e-9);
                for k in 0..3 {
                    let ray = q.apply(&p[k]).normalize();
                    assert!((ray - f[k]).norm() < 1e-6, "solution does not fit ray {k}");
                }
            }
        }
        eprintln!(
            "P3P: {cases} cases, worst error {worst:.2e}, mean {:.2} solutions, {rejected} near-degenerate draws rejected",
            sols as f64 / cases as f64
        );
        assert!(rejected < cases / 100);
    }

    #[test]
    fn degenerate_configurations_are_rejected() {
        let f = [
            Vector3::new(1.0, 0.1, 0.0).normalize(),
            Vector3::new(1.0, -0.1, 0.05).normalize(),
            Vector3::new(1.0, 0.0, -0.1).normalize(),
        ];
        // Collinear and coincident world points.
        let line = [
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(0.1, 0.0, 0.0),
            Vector3::new(0.3, 0.0, 0.0),
        ];
        assert_eq!(solve(&line, &f).unwrap_err(), Degenerate::CollinearPoints);
        let same = [Vector3::new(0.1, 0.2, 0.3); 3];
        assert_eq!(solve(&same, &f).unwrap_err(), Degenerate::CollinearPoints);
        // Camera in the plane of the three points: the rays are coplanar.
        let p = [
            Vector3::new(2.0, 0.1, 0.0),
            Vector3::new(2.0, -0.1, 0.0),
            Vector3::new(2.2, 0.0, 0.0),
        ];
        let fp: [Vector3<f64>; 3] = std::array::from_fn(|k| p[k].normalize());
        assert_eq!(solve(&p, &fp).unwrap_err(), Degenerate::CoplanarRays);
        // Two identical rays.
        let f2 = [f[0], f[0], f[2]];
        assert_eq!(solve(&p, &f2).unwrap_err(), Degenerate::CoplanarRays);
        // Nearly coplanar (1e-9 out of the plane) is rejected too, not answered with garbage.
        let mut fq = fp;
        fq[2] = (fq[2] + Vector3::new(0.0, 0.0, 1e-9)).normalize();
        assert!(solve(&p, &fq).is_err());
    }
}
