//! Multi-beacon marker, UAV body shape and camera mount, thesis §5.1.1.4 (L4850–4979), Fig 5.6,
//! Eq 5.10.
//!
//! Frames: the marker frame is the body frame B (x front, y left, z up, origin at the centre of
//! mass). The camera looks along body +x; the four arms run at ±45° and ±135° from it, so the
//! camera faces *between* two arms (Fig 5.6b). The dynamics' propeller numbering (MODEL §1)
//! only matters to the mixer; for the sensing geometry what counts is where the arms are with
//! respect to the camera, and the thesis places the camera between two of them.
//!
//! Layout (Fig 5.6, L4915–4950): b1, b2 on top of the two arms nearest the camera front; b3 on
//! the camera support at a height different from the arm length (no symmetry between the
//! beacons); b4 raised above the arms and off the centre line, which breaks the layout's mirror
//! symmetry; the red ID beacon below b4. The nominal coordinates below (with 17 cm arms) have a
//! circumsphere of ≈ 0.28 m (the thesis's l, §5.1.1.4, L4947); the layout is scaled about the
//! body centre to the configured l. The exact heights are ours: the thesis derives them from
//! βv, βh < θv, θh without reporting them (§5.1.1.4, L4931).

use nalgebra::{Matrix3, Vector3};

/// Nominal beacon positions for 17 cm arms \[m\]: b1 (front-right arm), b2 (front-left arm),
/// b3 (top of the camera support), b4 (raised, on a short bracket 11 cm left of the support).
///
/// b3's height and b4's position were chosen by a search over candidate layouts (the
/// `layout_search` diagnostic in the tests): among layouts whose beacons stay ≥ 7 cm apart in
/// projection from the front and back ±60° (so the merge threshold ends detection near 3.5–4 m),
/// this one maximises, over views all round at ±0.4 m of relative height, the reprojection error of
/// the best *wrong* association with an upright pose (≈ 4.5 px at 2 m for the real camera), so
/// that the fourth beacon separates the true pose from the P3P alternatives. A mirror-symmetric
/// layout (b4 on the centre line) has a wrong upright hypothesis within 1 px from the front.
pub const NOMINAL_BEACONS_B: [[f64; 3]; 4] = [
    [0.120, -0.120, 0.015],
    [0.120, 0.120, 0.015],
    [0.0, 0.0, 0.165],
    [0.0, 0.110, 0.100],
];
/// Nominal ID beacon position, below b4 (§5.1.1.4, L4949) \[m\].
pub const NOMINAL_ID_B: [f64; 3] = [0.0, 0.110, 0.060];

/// The marker: four localisation beacons and the pulsing ID beacon, in the body frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarkerLayout {
    /// Localisation beacons b1..b4 \[m\].
    pub beacons_b: [Vector3<f64>; 4],
    /// ID beacon \[m\].
    pub id_b: Vector3<f64>,
    /// Diffuser diameter \[m\].
    pub diffuser_m: f64,
    /// Circumsphere diameter l of the localisation beacons \[m\] (Eq 5.5).
    pub circumsphere_m: f64,
    /// Smallest distance between two localisation beacons \[m\].
    pub min_separation_m: f64,
}

impl MarkerLayout {
    /// The §5.1.1.4 layout scaled so that its circumsphere diameter is `circumsphere_m`.
    pub fn scaled(circumsphere_m: f64, diffuser_m: f64) -> Self {
        let nominal: [Vector3<f64>; 4] = NOMINAL_BEACONS_B.map(Vector3::from);
        let (_, r) = min_enclosing_sphere(&nominal);
        let s = circumsphere_m / (2.0 * r);
        let beacons_b = nominal.map(|b| b * s);
        let mut min_sep = f64::INFINITY;
        for i in 0..4 {
            for j in i + 1..4 {
                min_sep = min_sep.min((beacons_b[i] - beacons_b[j]).norm());
            }
        }
        Self {
            beacons_b,
            id_b: Vector3::from(NOMINAL_ID_B) * s,
            diffuser_m,
            circumsphere_m,
            min_separation_m: min_sep,
        }
    }
}

/// Centre and radius of the smallest sphere enclosing four points (exhaustive over the spheres
/// spanned by 2, 3 and 4 of them; exact for four points).
pub fn min_enclosing_sphere(p: &[Vector3<f64>; 4]) -> (Vector3<f64>, f64) {
    let contains = |c: &Vector3<f64>, r: f64| p.iter().all(|q| (q - c).norm() <= r * (1.0 + 1e-9));
    let mut best = (Vector3::zeros(), f64::INFINITY);
    let mut consider = |c: Vector3<f64>, r: f64| {
        if r < best.1 && contains(&c, r) {
            best = (c, r);
        }
    };
    for i in 0..4 {
        for j in i + 1..4 {
            let c = 0.5 * (p[i] + p[j]);
            consider(c, (p[i] - c).norm());
            for k in j + 1..4 {
                // Circumcentre of the triangle (i, j, k).
                let (a, b) = (p[j] - p[i], p[k] - p[i]);
                let axb = a.cross(&b);
                let d = 2.0 * axb.norm_squared();
                if d > 1e-18 {
                    let c = p[i] + (b * a.norm_squared() - a * b.norm_squared()).cross(&axb) / d;
                    consider(c, (p[i] - c).norm());
                }
            }
        }
    }
    // Circumsphere of all four.
    let m = Matrix3::from_rows(&[
        (p[1] - p[0]).transpose(),
        (p[2] - p[0]).transpose(),
        (p[3] - p[0]).transpose(),
    ]);
    if let Some(inv) = m.try_inverse() {
        let rhs = 0.5
            * Vector3::new(
                (p[1] - p[0]).norm_squared(),
                (p[2] - p[0]).norm_squared(),
                (p[3] - p[0]).norm_squared(),
            );
        let c = p[0] + inv * rhs;
        consider(c, (p[0] - c).norm());
    }
    best
}

/// A simple solid that blocks lines of sight.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Occluder {
    /// Sphere (centre, radius) \[m\].
    Sphere {
        /// Centre \[m\].
        c: Vector3<f64>,
        /// Radius \[m\].
        r: f64,
    },
    /// Capsule: the points within `r` of the segment a–b \[m\].
    Capsule {
        /// One end \[m\].
        a: Vector3<f64>,
        /// Other end \[m\].
        b: Vector3<f64>,
        /// Radius \[m\].
        r: f64,
    },
    /// Axis-aligned box (min and max corners) \[m\].
    Aabb {
        /// Minimum corner \[m\].
        min: Vector3<f64>,
        /// Maximum corner \[m\].
        max: Vector3<f64>,
    },
}

impl Occluder {
    /// Whether the segment p–q passes through the solid.
    #[inline]
    pub fn blocks(&self, p: &Vector3<f64>, q: &Vector3<f64>) -> bool {
        match *self {
            Occluder::Sphere { c, r } => point_segment_dist2(&c, p, q) < r * r,
            Occluder::Capsule { a, b, r } => segment_segment_dist2(p, q, &a, &b) < r * r,
            Occluder::Aabb { min, max } => segment_hits_aabb(p, q, &min, &max),
        }
    }
}

pub use crate::math::geom::{point_segment_dist2, segment_segment_dist2};

/// Slab test of segment p–q against an axis-aligned box.
#[inline]
pub fn segment_hits_aabb(
    p: &Vector3<f64>,
    q: &Vector3<f64>,
    min: &Vector3<f64>,
    max: &Vector3<f64>,
) -> bool {
    let d = q - p;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if d[k].abs() < 1e-15 {
            if p[k] < min[k] || p[k] > max[k] {
                return false;
            }
        } else {
            let inv = 1.0 / d[k];
            let (mut a, mut b) = ((min[k] - p[k]) * inv, (max[k] - p[k]) * inv);
            if a > b {
                std::mem::swap(&mut a, &mut b);
            }
            t0 = t0.max(a);
            t1 = t1.min(b);
            if t0 > t1 {
                return false;
            }
        }
    }
    true
}

/// The parts of a UAV that block lines of sight, in its body frame (simple shapes, enough for
/// UAVs occluding one another): the central hub, the four arms and the camera support. Spinning
/// propellers are treated as transparent.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyShape {
    /// Hub sphere centre \[m\] and radius \[m\] [chosen: 3.5 cm radius, 1 cm below the arm plane].
    pub hub: (Vector3<f64>, f64),
    /// Arm tips (at ±45°, ±135° from the camera axis) \[m\].
    pub arm_tips: [Vector3<f64>; 4],
    /// Arm tube radius \[m\] [chosen: 1 cm].
    pub arm_radius_m: f64,
    /// Top of the camera support \[m\].
    pub support_top_m: f64,
    /// Support radius \[m\] [chosen: 8 mm].
    pub support_radius_m: f64,
    /// Radius of a sphere around the origin that contains all of the above \[m\].
    pub bound_m: f64,
}

impl BodyShape {
    /// The body of a UAV with arms of `arm_m`, carrying `layout`.
    pub fn new(arm_m: f64, layout: &MarkerLayout) -> Self {
        let c = std::f64::consts::FRAC_1_SQRT_2 * arm_m;
        let arm_tips = [
            Vector3::new(c, -c, 0.0),
            Vector3::new(c, c, 0.0),
            Vector3::new(-c, c, 0.0),
            Vector3::new(-c, -c, 0.0),
        ];
        // The support carries b3 at its top: stop it under b3's diffuser.
        let support_top_m = layout.beacons_b[2].z - 0.5 * layout.diffuser_m - 0.002;
        let arm_radius_m = 0.01;
        let bound_m = (arm_m + arm_radius_m).max(support_top_m + 0.01).max(0.05);
        Self {
            hub: (Vector3::new(0.0, 0.0, -0.01), 0.035),
            arm_tips,
            arm_radius_m,
            support_top_m,
            support_radius_m: 0.008,
            bound_m,
        }
    }

    /// Whether the body-frame segment p–q passes through the body. `with_support` = false skips
    /// the support (the observer's own support is behind its camera).
    #[inline]
    pub fn blocks(&self, p: &Vector3<f64>, q: &Vector3<f64>, with_support: bool) -> bool {
        let o = Vector3::zeros();
        if point_segment_dist2(&self.hub.0, p, q) < self.hub.1 * self.hub.1 {
            return true;
        }
        let r2 = self.arm_radius_m * self.arm_radius_m;
        for tip in &self.arm_tips {
            if segment_segment_dist2(p, q, &o, tip) < r2 {
                return true;
            }
        }
        if with_support {
            let top = Vector3::new(0.0, 0.0, self.support_top_m);
            let s2 = self.support_radius_m * self.support_radius_m;
            if segment_segment_dist2(p, q, &o, &top) < s2 {
                return true;
            }
        }
        false
    }
}

/// Camera pose on its support: position in the body frame and rotation camera → body.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraMount {
    /// Optical centre in the body frame \[m\].
    pub pos_b: Vector3<f64>,
    /// Rotation camera → body (identity: the optical axis is body +x, parallel to the arm plane).
    pub r_bc: Matrix3<f64>,
}

impl CameraMount {
    /// Eq 5.10: the lowest camera height at which the arms stay out of the vertical FOV,
    /// `z = l_arm cos 45° tan(θv/2)` \[m\].
    pub fn eq_5_10_height(arm_m: f64, vfov_rad: f64) -> f64 {
        arm_m * std::f64::consts::FRAC_1_SQRT_2 * (0.5 * vfov_rad).tan()
    }

    /// Camera at `height_m` above the arm plane, 2 cm in front of the support, looking along +x.
    pub fn at_height(height_m: f64) -> Self {
        Self {
            pos_b: Vector3::new(0.02, 0.0, height_m),
            r_bc: Matrix3::identity(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_has_the_thesis_circumsphere_and_no_symmetry() {
        let nominal = NOMINAL_BEACONS_B.map(Vector3::from);
        let (_, r) = min_enclosing_sphere(&nominal);
        // The nominal layout with 17 cm arms is the thesis's 28 cm marker (±1 cm).
        assert!((2.0 * r - 0.28).abs() < 0.01, "nominal l = {}", 2.0 * r);
        eprintln!("nominal circumsphere {:.4} m", 2.0 * r);
        let m = MarkerLayout::scaled(0.22, 0.02);
        let (_, r) = min_enclosing_sphere(&m.beacons_b);
        assert!((2.0 * r - 0.22).abs() < 1e-9);
        // All six distances differ (except the b1/b2 mirror pair's distances to b3 and b4, which
        // the chirality of a rigid pose separates): b3's height is not the arm length (§5.1.1.4,
        // L4919–4921).
        let d = |i: usize, j: usize| (nominal[i] - nominal[j]).norm();
        assert!((d(0, 1) - d(0, 2)).abs() > 0.01 && (d(2, 3) - d(0, 1)).abs() > 0.01);
        // Non-coplanar: P3P plus a fourth point is well posed.
        let vol = (nominal[1] - nominal[0])
            .cross(&(nominal[2] - nominal[0]))
            .dot(&(nominal[3] - nominal[0]));
        assert!(vol.abs() > 1e-3);
    }

    #[test]
    fn enclosing_sphere_of_a_tetrahedron_and_of_a_flat_set() {
        let s = 1.0 / 3f64.sqrt();
        let tet = [
            Vector3::new(s, s, s),
            Vector3::new(s, -s, -s),
            Vector3::new(-s, s, -s),
            Vector3::new(-s, -s, s),
        ];
        let (c, r) = min_enclosing_sphere(&tet);
        assert!(c.norm() < 1e-9 && (r - 1.0).abs() < 1e-9);
        let flat = [
            Vector3::new(-1.0, 0.0, 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 0.2, 0.0),
            Vector3::new(0.0, -0.1, 0.1),
        ];
        let (c, r) = min_enclosing_sphere(&flat);
        assert!(c.norm() < 1e-9 && (r - 1.0).abs() < 1e-9);
    }

    #[test]
    fn occluder_primitives() {
        let p = Vector3::new(-1.0, 0.0, 0.0);
        let q = Vector3::new(1.0, 0.0, 0.0);
        assert!(
            Occluder::Sphere {
                c: Vector3::new(0.0, 0.05, 0.0),
                r: 0.1
            }
            .blocks(&p, &q)
        );
        assert!(
            !Occluder::Sphere {
                c: Vector3::new(0.0, 0.2, 0.0),
                r: 0.1
            }
            .blocks(&p, &q)
        );
        assert!(
            !Occluder::Sphere {
                c: Vector3::new(2.0, 0.0, 0.0),
                r: 0.5
            }
            .blocks(&p, &q)
        );
        let cap = Occluder::Capsule {
            a: Vector3::new(0.0, -1.0, 0.05),
            b: Vector3::new(0.0, 1.0, 0.05),
            r: 0.06,
        };
        assert!(cap.blocks(&p, &q));
        let boxo = Occluder::Aabb {
            min: Vector3::new(0.2, -0.1, -0.1),
            max: Vector3::new(0.3, 0.1, 0.1),
        };
        assert!(boxo.blocks(&p, &q));
        assert!(!boxo.blocks(&p, &Vector3::new(0.1, 0.0, 0.0)));
    }

    #[test]
    fn eq_5_10_keeps_the_arms_out_of_the_vertical_fov() {
        // Real camera: θv = 2 atan(120/220) ≈ 57°; 17 cm arms → z ≈ 6.6 cm.
        let vfov = 2.0 * (120.0f64 / 220.0).atan();
        let z = CameraMount::eq_5_10_height(0.17, vfov);
        assert!((z - 0.17 * std::f64::consts::FRAC_1_SQRT_2 * (120.0 / 220.0)).abs() < 1e-4);
        // The arm tip then lies exactly on the lower FOV edge.
        let tip_fwd = 0.17 * std::f64::consts::FRAC_1_SQRT_2;
        assert!(((z / tip_fwd).atan() - 0.5 * vfov).abs() < 1e-12);
    }
}
