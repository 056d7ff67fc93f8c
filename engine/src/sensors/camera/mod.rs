//! Camera-based relative positioning system, thesis §5.1.1 (L4175–4979) with the results of
//! §7.1.1 (L8549–9112); MODEL §5.
//!
//! Each UAV carries a camera and a marker of four blue localisation beacons plus a red ID beacon
//! that pulses at a per-UAV period ([`marker`], [`id`]). A frame is simulated at the level of
//! blobs, not pixels ([`blobs`]): project, occlude, size, perturb, merge, threshold. The real
//! extraction algorithm of Fig 5.2 then runs on those blobs ([`extraction`], [`p3p`]), so that
//! range limits, lost detections, wrong associations and ID delays come out of the algorithm
//! rather than from a statistical shortcut. Each marker with a decoded ID yields a
//! [`RelMeasurement`] in the observer's flying frame with the longitudinal–transversal
//! covariance of Eqs 5.5–5.8 ([`covariance`]); markers whose ID decodes to no UAV of the formation
//! yield nothing, and markers whose ID is still being decoded yield measurements marked
//! [`UNIDENTIFIED`](super::UNIDENTIFIED), which only the tracker's lost mode may use (§5.1.1.2,
//! L4605). The measurement's `target` comes from the decoded ID, never from the truth.
//!
//! **Timing** (§7.1.1.2, L8846–8852): a frame is captured when the previous one has been processed;
//! processing takes `frame_base_ms + frame_per_marker_ms · (markers extracted)`, which with the
//! defaults gives 20 Hz with one neighbour in view and 17 Hz with two. Captures fall on a 5 ms grid
//! of physics steps (the schedule keeps the exact times, so the mean rate is not quantised).
//! Measurements carry their capture time and are delivered `delay_ms` (150 ms) later by the
//! simulation.
//!
//! The relative pose is rotated from the camera into the flying frame L_i with the observer's
//! roll and pitch (§5.1.1.2, L4546–4548), taken here from the true attitude (the AHRS bias of the
//! vehicle model is not visible behind the sensor trait).

pub mod blobs;
pub mod config;
pub mod covariance;
pub mod extraction;
pub mod id;
pub mod marker;
pub mod p3p;
pub mod projection;
pub mod refine;

use super::{Capture, RelMeasurement, RelativeSensor};
use crate::dynamics::QuadState;
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::math::euler;
use crate::spatial::SpatialGrid;
use crate::world::World;
use blobs::{CameraPose, Image, ImageModel, Scene};
use config::CameraConfig;
use covariance::CovarianceParams;
use extraction::{ExtractParams, Extractor, Prior, pruning_metrics};
use id::IdCode;
use marker::{BodyShape, CameraMount, MarkerLayout, Occluder};
use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};
use projection::Intrinsics;
use rand::Rng;
use std::cell::RefCell;

/// Capture grid [s]: frames start on physics steps of this spacing. 5 ms: the exact schedule
/// keeps the mean rate (17 or 20 Hz) unquantised, a frame starts at most 5 ms late, and a
/// harness that records every capture opportunity (the characterisation) sees 200 per second.
const GRID_S: f64 = 0.005;

/// A track is offered to the extraction only after this many fused measurements [chosen: 5,
/// a quarter of a second of frames: a track started on a wrong pose has not yet settled on it].
pub const PRIOR_MIN_UPDATES: u32 = 5;
/// ... and only if updated within this time \[s\] [chosen: 0.5 s, half the marker timeout:
/// older, the estimate is a prediction the image no longer supports].
pub const PRIOR_MAX_AGE_S: f64 = 0.5;
/// Floor added to the tracker's position σ in the prior term \[m\] [chosen: 0.1 m: the
/// tracker lags the 150 ms-delayed measurements of a moving neighbour by up to ≈ 0.1 m at the
/// formation's 0.5 m/s].
pub const PRIOR_POS_FLOOR_M: f64 = 0.1;

/// Resolved parameters of the camera system.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraParams {
    /// Image formation.
    pub image: ImageModel,
    /// Extraction thresholds.
    pub extract: ExtractParams,
    /// Reported covariance.
    pub cov: CovarianceParams,
    /// σ of ψ_ij \[rad\].
    pub rel_yaw_std_rad: f64,
    /// ID pulse table.
    pub id: IdCode,
    /// Processing time without markers \[s\].
    pub frame_base_s: f64,
    /// Processing time per extracted marker \[s\].
    pub frame_per_marker_s: f64,
    /// Delivery delay \[s\].
    pub delay_s: f64,
    /// Sensing range cap \[m\] (`sensor.max_range_m`).
    pub max_range_m: f64,
}

impl CameraParams {
    /// From the scenario's `sensor.camera` section, the range cap and the arm length.
    pub fn new(cfg: &CameraConfig, max_range_m: f64, arm_m: f64) -> Self {
        let mut intr = Intrinsics::pinhole(cfg.width_px, cfg.height_px, cfg.resolved_focal_px());
        intr.k1 = cfg.k1;
        intr.k2 = cfg.k2;
        let layout = MarkerLayout::scaled(cfg.marker_circumsphere_m, cfg.diffuser_m);
        let body = BodyShape::new(arm_m, &layout);
        // Eq 5.10 plus 1 cm for the arm tubes' thickness.
        let h = cfg
            .mount_height_m
            .unwrap_or_else(|| CameraMount::eq_5_10_height(arm_m, intr.vfov_rad()) + 0.01);
        let image = ImageModel {
            intr,
            layout,
            body,
            mount: CameraMount::at_height(h),
            noise: cfg.resolved_pixel_noise(),
            noise_max_px: cfg.resolved_blob_noise_px(),
            halo_px: cfg.blob_halo_px,
            merge_px: cfg.merge_px,
            sigma_c1_px: cfg.sigma_c1_px,
            false_blobs: cfg.false_blobs_per_frame,
        };
        let (h1_max, h2_max) = calibrate_pruning(&image, cfg.prune_min_range_m);
        // Eq 5.8's pixel error of a projected centre, δp_c: the per-blob bound (floored at
        // 0.5 px, the blob centroid's own quantisation, so that a noise-free camera still
        // validates).
        let pixel_error_px = cfg.resolved_blob_noise_px().max(0.5);
        let extract = ExtractParams {
            intr,
            layout,
            sigma_c2: cfg.sigma_c2.unwrap_or(1.25 * h1_max),
            sigma_c3: cfg.sigma_c3.unwrap_or(1.25 * h2_max),
            sigma_c4_px: cfg.sigma_c4_factor * pixel_error_px,
            pixel_error_px,
            refine: cfg.refine,
            sigma_c5_px: cfg.sigma_c5_px,
            id_noise_margin_px: cfg.id_roi_noise_factor * cfg.resolved_blob_noise_px(),
            timeout_s: cfg.marker_timeout_s,
            halo_px: cfg.blob_halo_px,
            cos_max_tilt: cfg.max_marker_tilt_deg.to_radians().cos(),
        };
        Self {
            image,
            extract,
            cov: CovarianceParams {
                model: cfg.covariance,
                sigma_long_m: cfg.sigma_long_m,
                sigma_trans_m: cfg.sigma_trans_m,
                ref_range_m: cfg.sigma_ref_range_m,
                sigma_spherical_m: cfg.sigma_spherical_m,
            },
            rel_yaw_std_rad: cfg.rel_yaw_std_deg.to_radians(),
            id: IdCode {
                base_s: cfg.id_base_period_ms * 1e-3,
                step_s: cfg.id_period_step_ms * 1e-3,
                on_s: cfg.id_on_ms * 1e-3,
            },
            frame_base_s: cfg.frame_base_ms * 1e-3,
            frame_per_marker_s: cfg.frame_per_marker_ms * 1e-3,
            delay_s: cfg.delay_ms * 1e-3,
            max_range_m,
        }
    }

    /// Frame period with `n` markers extracted \[s\].
    #[inline]
    pub fn frame_period_s(&self, n: usize) -> f64 {
        self.frame_base_s + self.frame_per_marker_s * n as f64
    }
}

/// The Fig 7.2 procedure: the maxima of h1 and h2 over noise-free views of a marker at ranges
/// from `min_range_m` to 6 m, bearings across the image and attitudes all round (yaw) and
/// ±30° (roll, pitch). Deterministic grid, a few thousand projections.
pub fn calibrate_pruning(image: &ImageModel, min_range_m: f64) -> (f64, f64) {
    let intr = &image.intr;
    let (mut h1m, mut h2m) = (0.0f64, 0.0f64);
    let n_r = 16;
    for ir in 0..n_r {
        let r = min_range_m * (6.0 / min_range_m).powf(ir as f64 / (n_r - 1) as f64);
        for iu in 0..3 {
            for iv in 0..3 {
                // Directions towards the centre, the edges and the corners (80 % of the half-FOV).
                let u = intr.u0 + 0.8 * (iu as f64 - 1.0) * intr.u0;
                let v = intr.v0 + 0.8 * (iv as f64 - 1.0) * intr.v0;
                let dir = intr.bearing(&Vector2::new(u, v));
                let t = dir * r;
                for iy in 0..12 {
                    for it in 0..3 {
                        let yaw = iy as f64 * std::f64::consts::TAU / 12.0;
                        let tilt = (it as f64 - 1.0) * 30f64.to_radians();
                        let q = UnitQuaternion::from_euler_angles(tilt, 0.5 * tilt, yaw);
                        let mut px = [Vector2::zeros(); 4];
                        let mut area = [0.0; 4];
                        let mut ok = true;
                        for k in 0..4 {
                            let x = q * image.layout.beacons_b[k] + t;
                            match intr.project(&x) {
                                Some(p) => {
                                    px[k] = p;
                                    area[k] = image.blob_area(x.norm());
                                }
                                None => ok = false,
                            }
                        }
                        if ok {
                            let (h1, h2) = pruning_metrics(&px, &area);
                            h1m = h1m.max(h1);
                            h2m = h2m.max(h2);
                        }
                    }
                }
            }
        }
    }
    (h1m, h2m)
}

/// One marker extracted in a frame, with the full pose (diagnostics, characterisation, tests).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Detection {
    /// Capture time \[s\].
    pub t_capture_s: f64,
    /// Slot of the observer's extractor.
    pub slot: usize,
    /// Decoded UAV index, when known.
    pub id: Option<usize>,
    /// Marker → camera pose.
    pub pose_c: p3p::Pose,
    /// Position of the marker origin in the observer's flying frame \[m\].
    pub rel_pos_l: Vector3<f64>,
    /// Rotation marker (j's body) → observer's flying frame.
    pub r_lj: Matrix3<f64>,
    /// Blobs used (3 or 4).
    pub n_blobs: u8,
}

/// Per-observer state.
#[derive(Clone, Debug)]
struct Observer {
    /// The observer's tracker estimates offered for the next frame, by UAV index
    /// ([`CameraSystem::offer_tracks`]): position in L_i, ψ_ij, σ of the position term.
    priors: Vec<Option<(Vector3<f64>, f64, f64)>>,
    next_frame_s: f64,
    image: Image,
    extractor: Extractor,
    detections: Vec<Detection>,
    frames: u64,
}

/// The camera system of a formation: parameters plus each observer's image buffers, followed
/// markers and frame schedule.
#[derive(Clone, Debug)]
pub struct CameraSystem {
    /// Parameters.
    pub params: CameraParams,
    grid_steps: u64,
    obs: Vec<Observer>,
    obstacles: Vec<Occluder>,
    world: World,
    /// The UAVs near a pair that [`Self::beacon_views`] tests as occluders (reused; a
    /// `RefCell` because `detectable` takes `&self`).
    near_buf: RefCell<Vec<usize>>,
}

impl CameraSystem {
    /// For `n_uav` UAVs simulated at `physics_hz`.
    pub fn new(
        cfg: &CameraConfig,
        max_range_m: f64,
        arm_m: f64,
        n_uav: usize,
        physics_hz: u32,
    ) -> Self {
        let params = CameraParams::new(cfg, max_range_m, arm_m);
        let grid_steps = ((physics_hz as f64 * GRID_S).round() as u64).max(1);
        let obs = (0..n_uav)
            .map(|_| Observer {
                priors: vec![None; n_uav],
                next_frame_s: 0.0,
                image: Image::with_capacity(n_uav),
                extractor: Extractor::new(n_uav),
                detections: Vec::with_capacity(extraction::MAX_SLOTS),
                frames: 0,
            })
            .collect();
        Self {
            params,
            grid_steps,
            obs,
            obstacles: Vec::new(),
            world: World::default(),
            near_buf: RefCell::new(Vec::with_capacity(n_uav)),
        }
    }

    /// The same system, with lines of sight occluded by the obstacles of the arena.
    pub fn with_world(mut self, world: World) -> Self {
        self.world = world;
        self
    }

    /// Adds occluders (world frame) beyond the arena's obstacles (e.g. props in a test rig).
    pub fn set_obstacles(&mut self, obstacles: &[Occluder]) {
        self.obstacles.clear();
        self.obstacles.extend_from_slice(obstacles);
    }

    /// Markers extracted by observer `i` in its last frame (with or without ID).
    pub fn last_detections(&self, i: usize) -> &[Detection] {
        &self.obs[i].detections
    }

    /// The blobs of observer `i`'s last frame.
    pub fn last_image(&self, i: usize) -> &Image {
        &self.obs[i].image
    }

    /// Frames processed by observer `i`.
    pub fn frames(&self, i: usize) -> u64 {
        self.obs[i].frames
    }

    /// P3P problems solved in observer `i`'s last frame.
    pub fn last_p3p_calls(&self, i: usize) -> u32 {
        self.obs[i].extractor.p3p_calls
    }

    /// Offers observer `i`'s neighbour-tracker estimates at `t_s` to its next frame: the
    /// extraction breaks P3P's flip ambiguity with them (see [`extraction::Prior`]). Only tracks
    /// the measurements support are offered — active, not in lost mode, fused at least
    /// [`PRIOR_MIN_UPDATES`] measurements and updated within [`PRIOR_MAX_AGE_S`]; elsewhere the
    /// extraction relies on the image alone.
    pub fn offer_tracks(&mut self, i: usize, tracker: &NeighbourTracker, t_s: f64) {
        let pri = &mut self.obs[i].priors;
        pri.iter_mut().for_each(|p| *p = None);
        for (j, tr) in tracker.active() {
            if j < pri.len()
                && !tr.lost_mode
                && tr.n_updates >= PRIOR_MIN_UPDATES
                && t_s - tr.last_update_s <= PRIOR_MAX_AGE_S
            {
                let sigma = tr.rel_pos_cov_l().trace().max(0.0).sqrt() + PRIOR_POS_FLOOR_M;
                pri[j] = Some((tr.rel_pos_l(), tr.rel_yaw(), sigma));
            }
        }
    }

    /// Observer `i`'s camera in the world.
    fn camera(&self, s: &QuadState) -> CameraPose {
        CameraPose::of(s, &self.params.image.mount)
    }

    /// Rotation flying frame ← body of a UAV (its roll and pitch).
    fn r_lb(s: &QuadState) -> Matrix3<f64> {
        let (phi, theta, _) = euler(&s.q_wb);
        *UnitQuaternion::from_euler_angles(phi, theta, 0.0)
            .to_rotation_matrix()
            .matrix()
    }

    /// Processes one frame of observer `i` at `t_s` regardless of the schedule (characterisation
    /// and benches); returns the number of markers extracted.
    pub fn process_frame<R: Rng>(
        &mut self,
        at: Capture<'_>,
        rng: &mut R,
        out: &mut Vec<RelMeasurement>,
    ) -> usize {
        let (states, i, candidates, t_s) = at.parts();
        let p = &self.params;
        let ob = &mut self.obs[i];
        let n_uav = states.len();
        let id = &p.id;
        let scene = Scene {
            states,
            obstacles: &self.obstacles,
            world: &self.world,
        };
        p.image.form_image(
            &scene,
            i,
            candidates,
            |j| id.lit(j, t_s),
            rng,
            &mut ob.image,
        );
        let si = &states[i];
        let omega_c = p.image.mount.r_bc.transpose() * si.omega_b;
        let r_lb = Self::r_lb(si);
        let r_lc = r_lb * p.image.mount.r_bc;
        // The tracker's estimates of the followed markers with a decoded ID, in the camera frame.
        let mount = &p.image.mount;
        for slot in ob.extractor.slots.iter_mut() {
            slot.prior = None;
            if !slot.active {
                continue;
            }
            let Some(j) = slot
                .decoder
                .mean_interval_s()
                .and_then(|m| id.uav_of_interval(m, n_uav))
            else {
                continue;
            };
            if let Some((x_l, yaw_l, sigma)) = ob.priors[j] {
                slot.prior = Some(Prior {
                    t_c: mount.r_bc.transpose() * (r_lb.transpose() * x_l - mount.pos_b),
                    yaw_l,
                    sigma_t_m: sigma,
                });
            }
        }
        let n = ob
            .extractor
            .process(&p.extract, &ob.image, t_s, &omega_c, &r_lc);
        ob.frames += 1;
        ob.detections.clear();
        for (s, slot) in ob.extractor.slots.iter().enumerate() {
            if !slot.detected_now {
                continue;
            }
            let x_c = slot.pose.t;
            let rel_pos_l = r_lb * (p.image.mount.pos_b + p.image.mount.r_bc * x_c);
            let r_lj = r_lc * slot.pose.r;
            let target = slot
                .decoder
                .mean_interval_s()
                .and_then(|m| id.uav_of_interval(m, n_uav));
            ob.detections.push(Detection {
                t_capture_s: t_s,
                slot: s,
                id: target,
                pose_c: slot.pose,
                rel_pos_l,
                r_lj,
                n_blobs: slot.n_blobs,
            });
            // Markers with a decoded ID of another UAV reach the tracker under that ID; markers
            // whose ID is still being decoded reach it as UNIDENTIFIED, for the tracker's lost
            // mode only (§5.1.1.2, L4605); a marker decoded as the observer itself or as no UAV
            // of the formation is a false positive the ID check filtered out (§5.1.1.1, L4445).
            let j = match (target, slot.decoder.mean_interval_s()) {
                (Some(j), _) if j != i => j,
                (None, None) => super::UNIDENTIFIED,
                _ => continue,
            };
            let cov_c = p.cov.camera_frame(&x_c);
            let cov_pos_l = r_lc * cov_c * r_lc.transpose();
            let rel_yaw = r_lj[(1, 0)].atan2(r_lj[(0, 0)]);
            out.push(RelMeasurement {
                target: j,
                t_capture_s: t_s,
                rel_pos_l,
                cov_pos_l,
                rel_yaw: Some(rel_yaw),
                var_rel_yaw: p.rel_yaw_std_rad.powi(2),
            });
        }
        n
    }

    /// Noise-free views of j's beacons from i (for detectability and tests). The UAVs that may
    /// occlude them are those of the index `near` within reach of the rays: a ray runs from the
    /// camera c to a beacon within the marker's extent of p_j, so every point of it lies within
    /// |p_j − c| / 2 + the extent of the midpoint of c and p_j, and an occluder's bounding sphere
    /// within `bound_m` more.
    pub fn beacon_views(
        &self,
        states: &[QuadState],
        near: &SpatialGrid,
        i: usize,
        j: usize,
    ) -> [Option<blobs::BeaconView>; 5] {
        let cam = self.camera(&states[i]);
        let scene = Scene {
            states,
            obstacles: &self.obstacles,
            world: &self.world,
        };
        let im = &self.params.image;
        let pj = &states[j].pos_w;
        let extent = im
            .layout
            .beacons_b
            .iter()
            .chain(std::iter::once(&im.layout.id_b))
            .fold(0.0f64, |a, b| a.max(b.norm()));
        let mid = 0.5 * (cam.p_wc + pj);
        let reach = 0.5 * (pj - cam.p_wc).norm() + extent + im.body.bound_m;
        let mut others = self.near_buf.borrow_mut();
        // Ascending, as the pass over every UAV was (the result does not depend on the order).
        near.within_sorted(&mid, reach * (1.0 + 1e-9) + 1e-9, i, &mut others);
        im.beacon_views(&scene, &cam, i, j, others.iter().copied())
    }
}

impl RelativeSensor for CameraSystem {
    /// Geometric truth: within the range cap, and at least three localisation beacons in the
    /// image, unoccluded, above σc1 and not merged (what a tracked marker needs).
    fn detectable(&self, states: &[QuadState], near: &SpatialGrid, i: usize, j: usize) -> bool {
        if i == j {
            return false;
        }
        let r2 = (states[j].pos_w - states[i].pos_w).norm_squared();
        if r2 > self.params.max_range_m * self.params.max_range_m {
            return false;
        }
        let im = &self.params.image;
        ImageModel::enough_beacons(
            &self.beacon_views(states, near, i, j),
            im.merge_px,
            im.sigma_c1_px,
            3,
        )
    }

    fn period_steps(&self) -> u64 {
        self.grid_steps
    }

    fn max_range_m(&self) -> f64 {
        self.params.max_range_m
    }

    fn delay_s(&self) -> f64 {
        self.params.delay_s
    }

    fn measure<R: Rng>(&mut self, at: Capture<'_>, rng: &mut R, out: &mut Vec<RelMeasurement>) {
        let (i, t_s) = (at.observer, at.t_s);
        let next = self.obs[i].next_frame_s;
        if t_s + 1e-9 < next {
            return;
        }
        let n = self.process_frame(at, rng, out);
        // Keep the exact schedule (so the mean rate is not quantised by the capture grid) unless
        // the sensor was not called for a while.
        let base = if t_s - next > 0.01 { t_s } else { next };
        self.obs[i].next_frame_s = base + self.params.frame_period_s(n);
    }
}

#[cfg(test)]
mod tests;
