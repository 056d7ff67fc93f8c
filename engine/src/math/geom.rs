//! Small geometric queries shared by the sensors' line-of-sight and occlusion tests (the camera's
//! own-body occlusion, the IR system's UAV shapes).

use nalgebra::Vector3;

/// Squared distance from point c to segment p–q.
#[inline]
pub fn point_segment_dist2(c: &Vector3<f64>, p: &Vector3<f64>, q: &Vector3<f64>) -> f64 {
    #[cfg(test)]
    crate::spatial::spy::touch(c);
    let d = q - p;
    let l2 = d.norm_squared();
    let t = if l2 > 0.0 {
        ((c - p).dot(&d) / l2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p + d * t - c).norm_squared()
}

/// Squared distance between segments p1–q1 and p2–q2 (Ericson, Real-Time Collision Detection §5.1.9).
#[inline]
pub fn segment_segment_dist2(
    p1: &Vector3<f64>,
    q1: &Vector3<f64>,
    p2: &Vector3<f64>,
    q2: &Vector3<f64>,
) -> f64 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t);
    if a <= 1e-18 && e <= 1e-18 {
        return r.norm_squared();
    }
    if a <= 1e-18 {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= 1e-18 {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 1e-18 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    (p1 + d1 * s - (p2 + d2 * t)).norm_squared()
}
