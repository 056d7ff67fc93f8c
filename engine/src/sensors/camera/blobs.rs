//! Image formation at the measurement level (no renderer), thesis §5.1.1.1 (L4330–4380) and
//! Fig 5.2; MODEL §5 "Pipeline".
//!
//! For every beacon of every UAV near enough to matter: project it through the pin-hole model
//! (Eq 5.4, with the optional radial distortion), keep it if it lands in the image and its line of
//! sight is free — the observer's own hub and arms (the Eq 5.10 geometry), the observed UAV's
//! own body (the thesis's self-occlusions of the marker), every other UAV (hub, arms, support),
//! the obstacles of the arena ([`World`]) and any extra occluders — give it a pixel count from its distance (the 2 cm diffuser
//! plus a constant halo), and displace its centre by the bounded pixel noise. Blobs whose centres
//! are closer than the merge threshold become one blob at their area-weighted centroid (the
//! constant merge threshold of L9105 — what ends detection near 3.5–4 m); blue blobs below σc1
//! are dropped. Optional clutter adds false blobs of both colours.
//!
//! **Pixel noise** (L8250 gives only its maximum, 2.5 px): each blob centre gets an offset within
//! `pixel_noise_px`, independently per blob and frame, drawn by the [`PixelNoise`] model — uniform
//! on the disc (the `sim90` camera of §7.2) or a truncated isotropic Gaussian (the `real` camera,
//! fitted to Table 7.1).

use super::config::PixelNoise;
use super::marker::{BodyShape, CameraMount, MarkerLayout, Occluder};
use super::projection::Intrinsics;
use crate::dynamics::QuadState;
use crate::world::World;
use nalgebra::{Matrix3, Vector2, Vector3};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};

/// What produced a blob: kept for diagnostics and tests only — the extraction never reads it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BlobTruth {
    /// Beacon `beacon` (0–3 localisation, 4 ID) of UAV `uav`.
    Beacon {
        /// UAV index.
        uav: u32,
        /// Beacon index.
        beacon: u8,
    },
    /// Two or more blobs merged.
    Merged,
    /// Clutter.
    False,
}

/// One blob of the image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Blob {
    /// Centre \[px\].
    pub px: Vector2<f64>,
    /// Pixel count \[px\].
    pub area_px: f64,
    /// Origin (diagnostics only).
    pub truth: BlobTruth,
}

/// The blobs of one frame, in preallocated buffers (cleared, never shrunk).
#[derive(Clone, Debug, Default)]
pub struct Image {
    /// Blue (localisation) blobs.
    pub blue: Vec<Blob>,
    /// Red (ID) blobs.
    pub red: Vec<Blob>,
}

impl Image {
    /// Buffers for `n` beacons-bearing UAVs plus clutter.
    pub fn with_capacity(n_uav: usize) -> Self {
        Self {
            blue: Vec::with_capacity(4 * n_uav + 16),
            red: Vec::with_capacity(n_uav + 16),
        }
    }
}

/// Everything image formation needs about the cameras, markers and bodies.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageModel {
    /// Intrinsics.
    pub intr: Intrinsics,
    /// Marker layout.
    pub layout: MarkerLayout,
    /// UAV body shape (same for every UAV).
    pub body: BodyShape,
    /// Camera pose on the support.
    pub mount: CameraMount,
    /// Pixel-noise model.
    pub noise: PixelNoise,
    /// Bound of the pixel noise \[px\].
    pub noise_max_px: f64,
    /// Halo added to the geometric blob diameter \[px\].
    pub halo_px: f64,
    /// Merge threshold \[px\].
    pub merge_px: f64,
    /// σc1 \[px\].
    pub sigma_c1_px: f64,
    /// Mean false blobs per frame and colour.
    pub false_blobs: f64,
}

/// A camera's pose in the world: rotation camera → world and optical centre.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraPose {
    /// Rotation camera → world.
    pub r_wc: Matrix3<f64>,
    /// Optical centre \[m\].
    pub p_wc: Vector3<f64>,
    /// Observer body rotation body → world.
    pub r_wb: Matrix3<f64>,
}

impl CameraPose {
    /// The camera of a UAV in state `s`.
    #[inline]
    pub fn of(s: &QuadState, mount: &CameraMount) -> Self {
        let r_wb = *s.q_wb.to_rotation_matrix().matrix();
        Self {
            r_wc: r_wb * mount.r_bc,
            p_wc: s.pos_w + r_wb * mount.pos_b,
            r_wb,
        }
    }
}

/// What a camera looks at: every UAV's true state and the fixed occluders. Which UAVs a frame
/// forms an image of, or lets occlude, is the caller's choice, passed beside it.
#[derive(Clone, Copy, Debug)]
pub struct Scene<'a> {
    /// True states of every UAV, index = UAV id.
    pub states: &'a [QuadState],
    /// Extra occluders in the world frame (props of a test rig).
    pub obstacles: &'a [Occluder],
    /// The arena's obstacles.
    pub world: &'a World,
}

/// A beacon as the camera would see it without noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeaconView {
    /// Centre \[px\].
    pub px: Vector2<f64>,
    /// Pixel count \[px\].
    pub area_px: f64,
}

impl ImageModel {
    /// Pixel count of a beacon at distance `d_m`.
    #[inline]
    pub fn blob_area(&self, d_m: f64) -> f64 {
        let diam = self.intr.f_px * self.layout.diffuser_m / d_m.max(1e-3) + self.halo_px;
        std::f64::consts::FRAC_PI_4 * diam * diam
    }

    /// Noise-free views of UAV `j`'s five beacons (b1–b4, ID) from observer `i`, whose camera
    /// is `cam`: `None` for a beacon outside the image or occluded. `others` lists the UAVs that
    /// may occlude (any superset of the relevant ones; `i` and `j` are skipped); an iterator, so
    /// that "every UAV" and "the frame's candidates" each compile to their own loop.
    pub fn beacon_views(
        &self,
        scene: &Scene,
        cam: &CameraPose,
        i: usize,
        j: usize,
        others: impl Iterator<Item = usize> + Clone,
    ) -> [Option<BeaconView>; 5] {
        let Scene {
            states,
            obstacles,
            world,
        } = *scene;
        let sj = &states[j];
        let r_wb_j = *sj.q_wb.to_rotation_matrix().matrix();
        // Camera centre in j's body frame (for j's self-occlusion test).
        let cam_in_j = r_wb_j.transpose() * (cam.p_wc - sj.pos_w);
        let si = &states[i];
        let rd = 0.5 * self.layout.diffuser_m;
        let mut out = [None; 5];
        for (k, slot) in out.iter_mut().enumerate() {
            let b_b = if k < 4 {
                self.layout.beacons_b[k]
            } else {
                self.layout.id_b
            };
            let p_w = sj.pos_w + r_wb_j * b_b;
            let x_c = cam.r_wc.transpose() * (p_w - cam.p_wc);
            let Some(px) = self.intr.project(&x_c) else {
                continue;
            };
            if !self.intr.in_image(&px) {
                continue;
            }
            let d = x_c.norm();
            // The line of sight ends at the diffuser's surface.
            let f_end = 1.0 - rd / d;
            let p_end_w = cam.p_wc + (p_w - cam.p_wc) * f_end;
            // Observer's own hub and arms (its support is behind the camera).
            let a_i = self.mount.pos_b;
            let b_i = cam.r_wb.transpose() * (p_end_w - si.pos_w);
            if self.body.blocks(&a_i, &b_i, false) {
                continue;
            }
            // The observed UAV's own body.
            let b_j = cam_in_j + (b_b - cam_in_j) * f_end;
            if self.body.blocks(&cam_in_j, &b_j, true) {
                continue;
            }
            // Other UAVs: bounding sphere first.
            let mut blocked = false;
            let rb2 = self.body.bound_m * self.body.bound_m;
            for o in others.clone() {
                if o == i || o == j {
                    continue;
                }
                let so = &states[o];
                if super::marker::point_segment_dist2(&so.pos_w, &cam.p_wc, &p_end_w) >= rb2 {
                    continue;
                }
                let r_ow = so.q_wb.to_rotation_matrix().matrix().transpose();
                let a = r_ow * (cam.p_wc - so.pos_w);
                let b = r_ow * (p_end_w - so.pos_w);
                if self.body.blocks(&a, &b, true) {
                    blocked = true;
                    break;
                }
            }
            if blocked
                || obstacles.iter().any(|ob| ob.blocks(&cam.p_wc, &p_end_w))
                || (!world.is_empty() && world.blocked(&cam.p_wc, &p_end_w))
            {
                continue;
            }
            *slot = Some(BeaconView {
                px,
                area_px: self.blob_area(d),
            });
        }
        out
    }

    /// The geometric detectability condition (truth, no noise): at least `min_beacons`
    /// localisation beacons in the image, unoccluded, above σc1 and not merged with another.
    pub fn enough_beacons(
        views: &[Option<BeaconView>; 5],
        merge_px: f64,
        sigma_c1: f64,
        min_beacons: usize,
    ) -> bool {
        let mut n = 0;
        for a in 0..4 {
            let Some(va) = views[a] else { continue };
            if va.area_px < sigma_c1 {
                continue;
            }
            let merged = (0..4)
                .any(|b| b != a && views[b].is_some_and(|vb| (vb.px - va.px).norm() < merge_px));
            if !merged {
                n += 1;
            }
        }
        n >= min_beacons
    }

    /// One pixel offset of the noise model (see the module doc).
    #[inline]
    fn pixel_noise<R: Rng>(&self, rng: &mut R) -> Vector2<f64> {
        match self.noise {
            PixelNoise::UniformDisc {} => {
                if self.noise_max_px <= 0.0 {
                    return Vector2::zeros();
                }
                // Uniform in area: radius R·√u, angle 2π·v (two draws per blob).
                let u: f64 = rng.random();
                let v: f64 = rng.random();
                let (s, c) = (std::f64::consts::TAU * v).sin_cos();
                Vector2::new(c, s) * (self.noise_max_px * u.sqrt())
            }
            PixelNoise::Gaussian { std_px } => {
                if std_px <= 0.0 {
                    return Vector2::zeros();
                }
                for _ in 0..32 {
                    let n = Vector2::new(StandardNormal.sample(rng), StandardNormal.sample(rng))
                        * std_px;
                    if n.norm() <= self.noise_max_px {
                        return n;
                    }
                }
                Vector2::zeros()
            }
        }
    }

    /// Forms observer `i`'s image of the UAVs in `candidates` (which are also the only ones
    /// that may occlude); `lit(j)` says whether UAV j's ID beacon is on at the capture time.
    pub fn form_image<R: Rng>(
        &self,
        scene: &Scene,
        i: usize,
        candidates: &[usize],
        lit: impl Fn(usize) -> bool,
        rng: &mut R,
        img: &mut Image,
    ) {
        img.blue.clear();
        img.red.clear();
        let cam = CameraPose::of(&scene.states[i], &self.mount);
        for &j in candidates {
            if j == i {
                continue;
            }
            let views = self.beacon_views(scene, &cam, i, j, candidates.iter().copied());
            for (k, v) in views.iter().enumerate() {
                let Some(v) = v else { continue };
                if k == 4 && !lit(j) {
                    continue;
                }
                let blob = Blob {
                    px: v.px + self.pixel_noise(rng),
                    area_px: v.area_px,
                    truth: BlobTruth::Beacon {
                        uav: j as u32,
                        beacon: k as u8,
                    },
                };
                if k < 4 {
                    img.blue.push(blob);
                } else {
                    img.red.push(blob);
                }
            }
        }
        if self.false_blobs > 0.0 {
            for red in [false, true] {
                let n = poisson(self.false_blobs, rng);
                for _ in 0..n {
                    let b = Blob {
                        px: Vector2::new(
                            rng.random_range(0.0..self.intr.width_px),
                            rng.random_range(0.0..self.intr.height_px),
                        ),
                        area_px: rng.random_range(1.0..(4.0 * self.sigma_c1_px.max(1.0))),
                        truth: BlobTruth::False,
                    };
                    if red {
                        img.red.push(b);
                    } else {
                        img.blue.push(b);
                    }
                }
            }
        }
        merge_blobs(&mut img.blue, self.merge_px);
        merge_blobs(&mut img.red, self.merge_px);
        let c1 = self.sigma_c1_px;
        img.blue.retain(|b| b.area_px >= c1);
    }
}

/// Merges blobs closer than `merge_px` (area-weighted centroid, summed area), in place.
pub fn merge_blobs(blobs: &mut Vec<Blob>, merge_px: f64) {
    let m2 = merge_px * merge_px;
    'outer: loop {
        let n = blobs.len();
        for a in 0..n {
            for b in a + 1..n {
                if (blobs[a].px - blobs[b].px).norm_squared() < m2 {
                    let (ba, bb) = (blobs[a], blobs[b]);
                    let area = ba.area_px + bb.area_px;
                    blobs[a] = Blob {
                        px: (ba.px * ba.area_px + bb.px * bb.area_px) / area,
                        area_px: area,
                        truth: BlobTruth::Merged,
                    };
                    blobs.swap_remove(b);
                    continue 'outer;
                }
            }
        }
        break;
    }
}

/// A Poisson draw by inversion (small means only).
fn poisson<R: Rng>(mean: f64, rng: &mut R) -> usize {
    let l = (-mean).exp();
    let mut k = 0;
    let mut p: f64 = rng.random();
    while p > l && k < 64 {
        k += 1;
        p *= rng.random::<f64>();
    }
    k
}

#[cfg(test)]
mod tests {
    use super::super::config::{CameraConfig, CameraPreset};
    use super::*;
    use crate::rng::{Purpose, stream};

    fn model(preset: CameraPreset) -> ImageModel {
        let cfg = CameraConfig {
            preset,
            ..Default::default()
        };
        super::super::CameraParams::new(&cfg, 3.0, 0.17).image
    }

    /// Radii of `n` offsets of `m`'s noise model.
    fn radii(m: &ImageModel, n: usize, seed: u64) -> Vec<Vector2<f64>> {
        let mut rng = stream(seed, 0, Purpose::RelativeSensor);
        (0..n).map(|_| m.pixel_noise(&mut rng)).collect()
    }

    #[test]
    fn sim90_noise_is_uniform_on_the_2_5_px_disc() {
        let m = model(CameraPreset::Sim90);
        assert_eq!(m.noise, PixelNoise::UniformDisc {});
        let v = radii(&m, 40_000, 3);
        let r: Vec<f64> = v.iter().map(|x| x.norm()).collect();
        assert!(r.iter().all(|&r| r <= 2.5));
        // Uniform in area: half the draws inside R/√2, σ per axis R/2 = 1.25 px, no direction
        // preferred.
        let inner = r
            .iter()
            .filter(|&&r| r < 2.5 * std::f64::consts::FRAC_1_SQRT_2)
            .count();
        assert!(
            (inner as f64 / r.len() as f64 - 0.5).abs() < 0.01,
            "{inner}"
        );
        let sx = (v.iter().map(|x| x.x * x.x).sum::<f64>() / v.len() as f64).sqrt();
        let sy = (v.iter().map(|x| x.y * x.y).sum::<f64>() / v.len() as f64).sqrt();
        assert!(
            (sx - 1.25).abs() < 0.02 && (sy - 1.25).abs() < 0.02,
            "{sx} {sy}"
        );
        let mean = v.iter().sum::<Vector2<f64>>() / v.len() as f64;
        assert!(mean.norm() < 0.03);
        // Same stream, same draws.
        assert_eq!(v[..100], radii(&m, 100, 3)[..]);
    }

    #[test]
    fn real_noise_is_the_fitted_truncated_gaussian() {
        let m = model(CameraPreset::Real);
        assert_eq!(m.noise, PixelNoise::Gaussian { std_px: 0.25 });
        let v = radii(&m, 40_000, 4);
        let sx = (v.iter().map(|x| x.x * x.x).sum::<f64>() / v.len() as f64).sqrt();
        assert!((sx - 0.25).abs() < 0.01, "{sx}");
        assert!(v.iter().all(|x| x.norm() <= 2.5));
    }
}
