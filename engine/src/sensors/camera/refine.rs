//! Least-squares refinement of a marker pose on all its matched beacons (beyond the thesis,
//! `sensor.camera.refine`, docs/DEPARTURES.md).
//!
//! The thesis solves the marker pose by P3P on three blobs and uses the fourth only to pick and
//! validate the solution (§5.1.1.1, L4384–4393); least squares appears only for fewer than three
//! beacons (L4623–4628). Three exact correspondences put all the pixel noise of three blobs into
//! the pose and none of the fourth's information. The public monocular LED-marker estimators
//! refine the P3P pose by minimising the reprojection error of every matched LED; this is that
//! step: Levenberg–Marquardt on the 6-DoF pose (rotation as a left-multiplied rotation vector,
//! translation), residuals in pixels on the normalised image plane of the undistorted bearings.
//!
//! Our own code rather than a crate (kornia-3d's LM, sqpnp): the problem is at most four points
//! and six unknowns, so one iteration is a 6×6 Cholesky on the stack; a general solver would
//! allocate per call, pull in a large dependency tree and be slower at this size, and sqpnp
//! solves the global PnP we already have from P3P. No allocation.

use super::p3p::Pose;
use nalgebra::{Matrix6, Rotation3, Vector3, Vector6};

/// LM iterations at most [chosen: from a P3P start within a pixel or two of the optimum the
/// step falls below `STEP_TOL` within 3–4 iterations; 8 bounds the rare slow case].
const MAX_ITER: usize = 8;
/// Stop when the update is below this (rotation \[rad\] + translation \[m\]) [chosen: 1e-7, far
/// below any pose error that matters at the 0.1–1 px noise of the blobs].
const STEP_TOL: f64 = 1e-7;
/// Initial LM damping relative to the mean diagonal of JᵀJ [chosen: 1e-3, nearly Gauss–Newton;
/// raised ×10 on a rejected step, lowered ×10 on an accepted one].
const LAMBDA0: f64 = 1e-3;

/// Sum of squared reprojection errors \[px²\] of `pose` on the points `pts` (marker frame) with
/// measured unit bearings `f` (camera frame, x forward), focal `f_px`; `None` if a point falls
/// behind the camera.
pub fn cost(pose: &Pose, pts: &[Vector3<f64>], f: &[Vector3<f64>], f_px: f64) -> Option<f64> {
    let mut c = 0.0;
    for (x, b) in pts.iter().zip(f) {
        let xc = pose.apply(x);
        if xc.x < 1e-3 || b.x < 1e-6 {
            return None;
        }
        let ea = f_px * (xc.y / xc.x - b.y / b.x);
        let eb = f_px * (xc.z / xc.x - b.z / b.x);
        c += ea * ea + eb * eb;
    }
    Some(c)
}

/// Refines `pose` to minimise [`cost`] over `pts` ↔ `f` (at least three points; with three the
/// P3P pose is already exact). Returns the refined pose and its cost \[px²\], or the start
/// unchanged when it cannot improve it.
pub fn refine(pose: &Pose, pts: &[Vector3<f64>], f: &[Vector3<f64>], f_px: f64) -> (Pose, f64) {
    let Some(mut c) = cost(pose, pts, f, f_px) else {
        return (*pose, f64::INFINITY);
    };
    let mut cur = *pose;
    let mut lambda = -1.0;
    for _ in 0..MAX_ITER {
        let mut jtj = Matrix6::<f64>::zeros();
        let mut jtr = Vector6::<f64>::zeros();
        for (x, b) in pts.iter().zip(f) {
            let rx = cur.r * x;
            let xc = rx + cur.t;
            let inv = 1.0 / xc.x;
            let (a, bb) = (xc.y * inv, xc.z * inv);
            let ra = f_px * (a - b.y / b.x);
            let rb = f_px * (bb - b.z / b.x);
            // d(a, b)/dX_c, then dX_c/d(ω, δt) = (−[R x]×, I).
            let da = Vector3::new(-a * inv, inv, 0.0) * f_px;
            let db = Vector3::new(-bb * inv, 0.0, inv) * f_px;
            let ja_w = rx.cross(&da);
            let jb_w = rx.cross(&db);
            let ja = Vector6::new(ja_w.x, ja_w.y, ja_w.z, da.x, da.y, da.z);
            let jb = Vector6::new(jb_w.x, jb_w.y, jb_w.z, db.x, db.y, db.z);
            jtj += ja * ja.transpose() + jb * jb.transpose();
            jtr += ja * ra + jb * rb;
        }
        if lambda < 0.0 {
            lambda = LAMBDA0 * jtj.trace() / 6.0;
        }
        let mut accepted = false;
        for _ in 0..6 {
            let mut a = jtj;
            for k in 0..6 {
                a[(k, k)] += lambda;
            }
            let Some(ch) = a.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let d = ch.solve(&(-jtr));
            let w = Vector3::new(d[0], d[1], d[2]);
            let cand = Pose {
                r: *(Rotation3::new(w) * Rotation3::from_matrix_unchecked(cur.r)).matrix(),
                t: cur.t + Vector3::new(d[3], d[4], d[5]),
            };
            match cost(&cand, pts, f, f_px) {
                Some(cn) if cn <= c => {
                    let step = d.norm();
                    cur = cand;
                    c = cn;
                    lambda = (lambda * 0.1).max(1e-12);
                    accepted = true;
                    if step < STEP_TOL {
                        return (cur, c);
                    }
                    break;
                }
                _ => lambda *= 10.0,
            }
        }
        if !accepted {
            break;
        }
    }
    (cur, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    fn bearings(pose: &Pose, pts: &[Vector3<f64>; 4], noise: &[[f64; 2]; 4]) -> [Vector3<f64>; 4] {
        let mut out = [Vector3::zeros(); 4];
        for k in 0..4 {
            let x = pose.apply(&pts[k]);
            out[k] =
                Vector3::new(1.0, x.y / x.x + noise[k][0], x.z / x.x + noise[k][1]).normalize();
        }
        out
    }

    #[test]
    fn converges_to_the_exact_pose_from_a_perturbed_start_and_lowers_the_cost_under_noise() {
        let pts = [
            Vector3::new(0.1, 0.0, 0.05),
            Vector3::new(-0.05, 0.1, -0.02),
            Vector3::new(-0.05, -0.1, 0.0),
            Vector3::new(0.0, 0.02, 0.12),
        ];
        let truth = Pose {
            r: *UnitQuaternion::from_euler_angles(0.1, -0.2, 2.9)
                .to_rotation_matrix()
                .matrix(),
            t: Vector3::new(2.0, 0.3, -0.1),
        };
        let f = bearings(&truth, &pts, &[[0.0; 2]; 4]);
        let start = Pose {
            r: Rotation3::new(Vector3::new(0.03, -0.02, 0.05)).matrix() * truth.r,
            t: truth.t + Vector3::new(0.08, -0.02, 0.03),
        };
        let (p, c) = refine(&start, &pts, &f, 160.0);
        assert!(c < 1e-12, "{c}");
        assert!((p.t - truth.t).norm() < 1e-6);
        assert!((p.r - truth.r).norm() < 1e-6);
        // Noisy bearings: the refined cost is no larger than the start's.
        let fn_ = bearings(
            &truth,
            &pts,
            &[
                [0.004, -0.002],
                [-0.003, 0.001],
                [0.0, 0.005],
                [0.002, 0.002],
            ],
        );
        let c0 = cost(&truth, &pts, &fn_, 160.0).unwrap();
        let (_, c1) = refine(&truth, &pts, &fn_, 160.0);
        assert!(c1 < c0, "{c1} {c0}");
    }
}
