//! Relative pose and ID extraction from the blobs of one frame, thesis §5.1.1.1 (L4330–4450),
//! Fig 5.2, and the threshold calibration of §7.1.1.1 (L8600–8650, Fig 7.2).
//!
//! 1. **Tracked markers first** (the "Saved Markers" of Fig 5.2): each marker seen recently has a
//!    predicted pose (last pose, its camera-frame velocity and the observer's gyro rotation since).
//!    Its beacons' predicted pixels are associated with the nearest unused blobs; with four
//!    associations P3P runs on three and the fourth must reproject within σc4 (each of the four
//!    triples is tried and the one whose remaining beacon reprojects best wins, see
//!    `best_of_assignment`: one fixed triple is ill-conditioned in attitude where its plane
//!    faces the camera); with three (a
//!    beacon merged, occluded or outside the image) the missing beacon's new projection must
//!    agree with its prediction — "validated by an additional beacon projection from the
//!    previous image". If the prediction fails, the blobs inside the marker's ROI (the predicted
//!    marker extent plus a margin) are searched combinatorially.
//! 2. **New markers**: every 4-blob set of the remaining blobs, pruned by h1 (std of the pairwise
//!    blob distances over the mean pixel count, σc2) and h2 (std of the pixel counts, σc3);
//!    every one of the 24 beacon associations goes through P3P on three blobs (each triple), the
//!    solution is chosen by the remaining one and rejected above σc4. The best set is accepted, its blobs
//!    consumed, and the search repeats.
//! 3. **ID**: for every marker found, a red blob of at least σc5 pixels near the predicted ID
//!    beacon marks the pulse as lit; the pulse-interval histogram ([`super::id`]) decodes the ID.
//!
//! No allocation per frame: the slots and scratch buffers are preallocated per observer.

use super::blobs::Image;
use super::id::IdDecoder;
use super::marker::MarkerLayout;
use super::p3p::{self, Pose};
use super::projection::Intrinsics;
use super::refine;
use crate::math::wrap_pi;
use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// Markers one observer can follow at once.
pub const MAX_SLOTS: usize = 8;
/// Blobs considered for new-marker search (the largest ones), bounding the C(n, 4) work.
pub const MAX_SEARCH_BLOBS: usize = 12;

/// The 24 assignments of four blobs to the four beacons.
const PERMS: [[usize; 4]; 24] = {
    let mut out = [[0usize; 4]; 24];
    let mut n = 0;
    let mut a = 0;
    while a < 4 {
        let mut b = 0;
        while b < 4 {
            let mut c = 0;
            while c < 4 {
                if a != b && b != c && a != c {
                    out[n] = [a, b, c, 6 - a - b - c];
                    n += 1;
                }
                c += 1;
            }
            b += 1;
        }
        a += 1;
    }
    out
};

/// The three associations fed to P3P when association `k` is the check (index = the check).
const TRIPLES: [[usize; 3]; 4] = [[1, 2, 3], [0, 2, 3], [0, 1, 3], [0, 1, 2]];

/// Thresholds and geometry of the extraction.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtractParams {
    /// Intrinsics (the calibrated camera).
    pub intr: Intrinsics,
    /// Marker layout.
    pub layout: MarkerLayout,
    /// σc2: maximum h1.
    pub sigma_c2: f64,
    /// σc3: maximum h2 \[px\].
    pub sigma_c3: f64,
    /// σc4: maximum reprojection error of the fourth beacon \[px\], proportional to
    /// `pixel_error_px` (§7.1.1.1, L8640–8645).
    pub sigma_c4_px: f64,
    /// The pixel error of a blob centre that Eq 5.8 maps to the bearing error (δp_c, the
    /// per-blob bound of the pixel noise) \[px\]: the unit of the check errors.
    pub pixel_error_px: f64,
    /// Refine every validated P3P pose on all matched beacons (`sensor.camera.refine`, beyond
    /// the thesis).
    pub refine: bool,
    /// σc5: minimum ID blob pixel count \[px\].
    pub sigma_c5_px: f64,
    /// Noise allowance of the ID beacon's search radius \[px\]: added to the distance-dependent
    /// ROI of §5.1.1.1 (L4415–4418), see [`Extractor::process`] step 3.
    pub id_noise_margin_px: f64,
    /// Forget a marker not seen for this long \[s\].
    pub timeout_s: f64,
    /// Blob halo of the blob-size model \[px\] (to predict a beacon's pixel count).
    pub halo_px: f64,
    /// Cosine of the largest tilt of a neighbour's marker from the vertical that a hypothesis may
    /// have: quadrotors fly nearly level, and the observer knows its own roll and pitch (IMU), so
    /// strongly tilted P3P solutions are the flip ambiguity, not the neighbour.
    pub cos_max_tilt: f64,
}

/// Gain of the ROI prediction's rate on the position innovation per frame [chosen: 0.1: with
/// the 2.5 px camera a single pose's range is off by up to 0.3–0.5 m at 2.5 m, which a gain of
/// 0.5 turned into rates of several m/s and ROIs beside the marker (each miss re-started it in
/// a new slot); neighbours move at ≤ 1 m/s, i.e. a few pixels per frame, inside the ROI margin
/// even unpredicted].
const VEL_GAIN: f64 = 0.1;
/// Cap of that rate \[m/s\] [chosen: 2 m/s, twice the fastest formation speed of §7.2].
const MAX_VEL_MPS: f64 = 2.0;

/// σ of the relative yaw in the tracker-estimate term of the hypothesis cost \[rad\] [chosen:
/// 15°, Table 7.1's bound on the camera's attitude error: a hypothesis that far from the
/// filtered ψ_ij costs as much as a check error of δp_c; the flip alternatives of P3P differ from
/// the true pose by 30–180° in ψ_ij].
pub const PRIOR_YAW_SIGMA_RAD: f64 = 15.0 * std::f64::consts::PI / 180.0;

/// The neighbour tracker's filtered estimate of a followed marker, in this frame's camera frame
/// (set by the camera system before each frame from the observer's own tracker: what a real UAV
/// knows).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Prior {
    /// Marker origin in the camera frame \[m\].
    pub t_c: Vector3<f64>,
    /// ψ_ij in the observer's flying frame \[rad\].
    pub yaw_l: f64,
    /// σ of the position term \[m\].
    pub sigma_t_m: f64,
}

/// A tracked beacon is not associated with a blob larger than this multiple of its predicted
/// pixel count: such a blob is two beacons merged, and its centroid would bias the pose.
const MERGED_AREA_RATIO: f64 = 1.6;

impl ExtractParams {
    /// Predicted pixel count of a beacon at distance `d_m` (the image model's law).
    #[inline]
    pub fn expected_area(&self, d_m: f64) -> f64 {
        let diam = self.intr.f_px * self.layout.diffuser_m / d_m.max(1e-3) + self.halo_px;
        std::f64::consts::FRAC_PI_4 * diam * diam
    }
}

/// One followed marker.
#[derive(Clone, Copy, Debug)]
pub struct MarkerSlot {
    /// In use.
    pub active: bool,
    /// Marker → camera pose at the last detection.
    pub pose: Pose,
    /// Camera-frame rate of the marker origin [m/s] (for the ROI prediction).
    pub vel_c: Vector3<f64>,
    /// Time of the last detection \[s\].
    pub last_t: f64,
    /// Time of the first detection \[s\].
    pub first_t: f64,
    /// Detected in the current frame.
    pub detected_now: bool,
    /// Blobs used in the current frame (3 or 4).
    pub n_blobs: u8,
    /// Reprojection error of the check beacon in the current frame \[px\].
    pub check_err_px: f64,
    /// Pulse-interval histogram.
    pub decoder: IdDecoder,
    /// The ID blob was found lit in the current frame.
    pub id_lit_now: bool,
    /// The tracker's estimate of this marker for the current frame, if any.
    pub prior: Option<Prior>,
}

impl Default for MarkerSlot {
    fn default() -> Self {
        Self {
            active: false,
            pose: Pose::IDENTITY,
            vel_c: Vector3::zeros(),
            last_t: f64::NEG_INFINITY,
            first_t: 0.0,
            detected_now: false,
            n_blobs: 0,
            check_err_px: 0.0,
            decoder: IdDecoder::default(),
            id_lit_now: false,
            prior: None,
        }
    }
}

/// Per-observer extraction state: the slots and the scratch buffers.
#[derive(Clone, Debug)]
pub struct Extractor {
    /// Followed markers.
    pub slots: [MarkerSlot; MAX_SLOTS],
    bearings: Vec<Vector3<f64>>,
    used: Vec<bool>,
    search: Vec<usize>,
    /// World up in the camera frame for the current frame (from the observer's roll and pitch).
    up_c: Vector3<f64>,
    /// Rotation camera → observer's flying frame for the current frame.
    r_lc: Matrix3<f64>,
    /// P3P problems solved in the last frame (cost accounting for benches and tests).
    pub p3p_calls: u32,
}

/// h1 and h2 of a 4-blob configuration (§7.1.1.1): h1 = std of the six pairwise distances over
/// the mean pixel count, h2 = std of the pixel counts.
pub fn pruning_metrics(px: &[Vector2<f64>; 4], area: &[f64; 4]) -> (f64, f64) {
    let mut d = [0.0; 6];
    let mut n = 0;
    for a in 0..4 {
        for b in a + 1..4 {
            d[n] = (px[a] - px[b]).norm();
            n += 1;
        }
    }
    let std = |x: &[f64]| {
        let m = x.iter().sum::<f64>() / x.len() as f64;
        (x.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / x.len() as f64).sqrt()
    };
    let mean_area = area.iter().sum::<f64>() / 4.0;
    (std(&d) / mean_area.max(1e-9), std(area))
}

/// A pose hypothesis and its quality.
#[derive(Clone, Copy, Debug)]
struct Hypothesis {
    pose: Pose,
    /// Check error: the reprojection error of the beacon not fed to P3P \[px\].
    err_px: f64,
    /// Selection cost ([`Extractor::cost`]).
    cost: f64,
    blobs: [usize; 4],
    n: usize,
}

impl Extractor {
    /// Buffers for images of up to `n_uav` markers plus clutter.
    pub fn new(n_uav: usize) -> Self {
        let cap = 4 * n_uav + 16;
        Self {
            slots: [MarkerSlot::default(); MAX_SLOTS],
            bearings: Vec::with_capacity(cap),
            used: Vec::with_capacity(cap),
            search: Vec::with_capacity(cap),
            up_c: Vector3::z(),
            r_lc: Matrix3::identity(),
            p3p_calls: 0,
        }
    }

    /// Processes one frame captured at `t_s`; `omega_c` is the observer's angular velocity in
    /// the camera frame (gyro), used to predict where tracked markers moved; `r_lc` rotates the
    /// camera frame into the observer's flying frame (its roll and pitch). Returns the number of
    /// markers detected.
    pub fn process(
        &mut self,
        p: &ExtractParams,
        img: &Image,
        t_s: f64,
        omega_c: &Vector3<f64>,
        r_lc: &Matrix3<f64>,
    ) -> usize {
        self.p3p_calls = 0;
        self.r_lc = *r_lc;
        self.up_c = r_lc.transpose() * Vector3::z();
        self.bearings.clear();
        self.used.clear();
        for b in &img.blue {
            self.bearings.push(p.intr.bearing(&b.px));
            self.used.push(false);
        }
        // 1. Tracked markers.
        for s in 0..MAX_SLOTS {
            let slot = &mut self.slots[s];
            slot.detected_now = false;
            slot.id_lit_now = false;
            if !slot.active {
                continue;
            }
            if t_s - slot.last_t > p.timeout_s {
                slot.active = false;
                continue;
            }
            let pred = predict(slot, t_s, omega_c);
            let prior = slot.prior;
            if let Some(h) = self.track(p, img, &pred, prior.as_ref()) {
                self.accept(s, &h, &pred, t_s);
            }
        }
        // 2. New markers among the blobs left.
        loop {
            self.search.clear();
            for (k, u) in self.used.iter().enumerate() {
                if !*u {
                    self.search.push(k);
                }
            }
            if self.search.len() < 4 {
                break;
            }
            if self.search.len() > MAX_SEARCH_BLOBS {
                // Keep the largest blobs (beacons are larger than most clutter).
                let blue = &img.blue;
                self.search
                    .sort_unstable_by(|a, b| blue[*b].area_px.total_cmp(&blue[*a].area_px));
                self.search.truncate(MAX_SEARCH_BLOBS);
            }
            let Some(h) = self.search_sets(p, img, None, None) else {
                break;
            };
            // A marker lost for a few frames re-appears where its slot predicts it: keep the slot
            // and its ID histogram (the thesis's "lost mode" serves the same purpose, §5.1.1.2,
            // L4605).
            // (Of several such slots, the one with the most ID samples.)
            let mut target: Option<(usize, Pose)> = None;
            for s in 0..MAX_SLOTS {
                let sl = &self.slots[s];
                if sl.active && !sl.detected_now {
                    let pred = predict(sl, t_s, omega_c);
                    if same_marker(p, &pred, &h.pose)
                        && target.is_none_or(|(b, _)| {
                            sl.decoder.samples() > self.slots[b].decoder.samples()
                        })
                    {
                        target = Some((s, pred));
                    }
                }
            }
            // Other followed markers predicted where this one is are its stale copies.
            for o in 0..MAX_SLOTS {
                if target.is_some_and(|(s, _)| s == o) {
                    continue;
                }
                let sl = &self.slots[o];
                if sl.active
                    && !sl.detected_now
                    && same_marker(p, &predict(sl, t_s, omega_c), &h.pose)
                {
                    self.slots[o].active = false;
                }
            }
            let (s, pred) = match target {
                Some(x) => x,
                None => {
                    // A free slot, else the one seen longest ago.
                    let s = (0..MAX_SLOTS)
                        .find(|&s| !self.slots[s].active)
                        .unwrap_or_else(|| {
                            (0..MAX_SLOTS)
                                .min_by(|&a, &b| {
                                    self.slots[a].last_t.total_cmp(&self.slots[b].last_t)
                                })
                                .expect("slots")
                        });
                    let sl = &mut self.slots[s];
                    sl.active = true;
                    sl.first_t = t_s;
                    sl.vel_c = Vector3::zeros();
                    sl.decoder.reset();
                    sl.last_t = t_s;
                    sl.pose = h.pose;
                    (s, h.pose)
                }
            };
            self.accept(s, &h, &pred, t_s);
        }
        // 3. ID beacon of every marker found.
        let mut n = 0;
        for slot in self.slots.iter_mut().filter(|s| s.detected_now) {
            n += 1;
            let x_id = slot.pose.apply(&p.layout.id_b);
            let range = slot.pose.t.norm();
            let lit = p.intr.project(&x_id).is_some_and(|px_id| {
                let r = 3.0f64.max(0.15 * p.intr.f_px * p.layout.circumsphere_m / range)
                    + p.id_noise_margin_px;
                img.red
                    .iter()
                    .any(|b| b.area_px >= p.sigma_c5_px && (b.px - px_id).norm() < r)
            });
            slot.id_lit_now = lit;
            slot.decoder.observe(t_s, lit);
        }
        n
    }

    fn accept(&mut self, s: usize, h: &Hypothesis, pred: &Pose, t_s: f64) {
        let slot = &mut self.slots[s];
        let dt = t_s - slot.last_t;
        if dt > 1e-6 {
            // Camera-frame rate from the innovation of the position (an α–β filter's β step).
            slot.vel_c += VEL_GAIN * (h.pose.t - pred.t) / dt;
            if slot.vel_c.norm() > MAX_VEL_MPS {
                slot.vel_c *= MAX_VEL_MPS / slot.vel_c.norm();
            }
        }
        slot.pose = h.pose;
        slot.last_t = t_s;
        slot.detected_now = true;
        slot.n_blobs = h.n as u8;
        slot.check_err_px = h.err_px;
        for &b in &h.blobs[..h.n] {
            self.used[b] = true;
        }
    }

    /// Tracked-marker extraction from a predicted pose (§5.1.1.1, L4395–4413). The ROI is the
    /// predicted marker extent plus a margin. Whenever four blobs lie in it, the four-blob
    /// association is made and validated like a new marker's (every visible beacon checks the
    /// pose, σc4): first the association nearest the predicted beacon pixels, then every
    /// association of the ROI's blobs. Only when the ROI holds three blobs (a beacon merged,
    /// occluded or outside the image) does the thesis's short cut apply: three blob associations,
    /// the P3P solution validated by the missing beacon's projection from the previous image.
    /// (Validating three blobs against the previous pose while the fourth blob is visible let a
    /// wrong association or a P3P flip that the fourth blob contradicts follow the marker.)
    fn track(
        &mut self,
        p: &ExtractParams,
        img: &Image,
        pred: &Pose,
        prior: Option<&Prior>,
    ) -> Option<Hypothesis> {
        let range = pred.t.norm().max(0.1);
        let size_px = p.intr.f_px * p.layout.circumsphere_m / range;
        let gate = 6.0f64.max(0.3 * size_px);
        // Predicted beacon pixels and their nearest unused blobs.
        let mut pp = [Vector2::zeros(); 4];
        let mut assoc = [usize::MAX; 4];
        for k in 0..4 {
            let x = pred.apply(&p.layout.beacons_b[k]);
            let Some(q) = p.intr.project(&x) else {
                continue;
            };
            pp[k] = q;
            let max_area = MERGED_AREA_RATIO * p.expected_area(x.norm());
            let mut best = (gate, usize::MAX);
            for (bi, b) in img.blue.iter().enumerate() {
                if self.used[bi] || b.area_px > max_area {
                    continue;
                }
                let d = (b.px - q).norm();
                if d < best.0 {
                    best = (d, bi);
                }
            }
            assoc[k] = best.1;
        }
        // Distinct associations only.
        for a in 0..4 {
            for b in a + 1..4 {
                if assoc[a] != usize::MAX && assoc[a] == assoc[b] {
                    assoc[b] = usize::MAX;
                }
            }
        }
        // The ROI's blobs.
        let (mut lo, mut hi) = (pp[0], pp[0]);
        for q in &pp[1..] {
            lo = lo.inf(q);
            hi = hi.sup(q);
        }
        let margin = 8.0 + 0.5 * size_px;
        self.search.clear();
        let max_area =
            MERGED_AREA_RATIO * p.expected_area((range - 0.5 * p.layout.circumsphere_m).max(0.1));
        for (bi, b) in img.blue.iter().enumerate() {
            if !self.used[bi]
                && b.area_px <= max_area
                && b.px.x > lo.x - margin
                && b.px.x < hi.x + margin
                && b.px.y > lo.y - margin
                && b.px.y < hi.y + margin
                && self.search.len() < 8
            {
                self.search.push(bi);
            }
        }
        // Two beacons merged into one blob: its pixel count is about the sum of two. Judged
        // against the ROI's smallest blob as well as the prediction, so that a prediction too
        // near (a wrong pose) cannot admit the merged blob and confirm itself.
        if self.search.len() >= 2 {
            let blue = &img.blue;
            let amin = self
                .search
                .iter()
                .map(|&k| blue[k].area_px)
                .fold(f64::INFINITY, f64::min);
            self.search
                .retain(|&k| blue[k].area_px <= MERGED_AREA_RATIO * amin);
            for a in assoc.iter_mut() {
                if *a != usize::MAX && blue[*a].area_px > MERGED_AREA_RATIO * amin {
                    *a = usize::MAX;
                }
            }
        }
        let n_assoc = assoc.iter().filter(|&&a| a != usize::MAX).count();
        if self.search.len() >= 4 {
            // Four blobs in the ROI: four-blob association and validation.
            if n_assoc == 4
                && let Some(h) = self.best_of_assignment(p, img, &assoc, prior)
                && h.err_px <= p.sigma_c4_px
            {
                return Some(h);
            }
            return self.search_sets(p, img, Some(pred), prior);
        }
        if n_assoc == 3 {
            // Three beacons: the missing one is checked against its projection from the
            // previous image.
            let miss = (0..4)
                .find(|&k| assoc[k] == usize::MAX)
                .expect("one missing");
            let tri = TRIPLES[miss];
            if let Some(h) = self.three_blob(
                p,
                &tri,
                &[assoc[tri[0]], assoc[tri[1]], assoc[tri[2]]],
                miss,
                &pp[miss],
                size_px,
                prior,
            ) {
                return Some(h);
            }
        }
        if self.search.len() == 3 {
            // Any three ROI blobs as any three beacons, validated against the prediction.
            let bl = [self.search[0], self.search[1], self.search[2]];
            let mut best: Option<Hypothesis> = None;
            for perm in &PERMS {
                let tri = [perm[0], perm[1], perm[2]];
                if let Some(h) =
                    self.three_blob(p, &tri, &bl, perm[3], &pp[perm[3]], size_px, prior)
                    && best.is_none_or(|x| h.cost < x.cost)
                {
                    best = Some(h);
                }
            }
            return best;
        }
        None
    }

    /// The selection cost of a pose hypothesis: its check error over the Eq 5.8 pixel error,
    /// squared, plus — when the neighbour tracker's filtered estimate of this marker is
    /// available — its distance from that estimate in position and relative yaw, each over its
    /// σ, squared. Among the hypotheses the measurements admit (within σc4), the tracker
    /// breaks the flip ambiguity where the check error cannot.
    #[inline]
    fn cost(&self, p: &ExtractParams, pose: &Pose, err_px: f64, prior: Option<&Prior>) -> f64 {
        let e = err_px / p.pixel_error_px;
        let mut c = e * e;
        if let Some(pr) = prior {
            let dt = (pose.t - pr.t_c).norm() / pr.sigma_t_m;
            let m = self.r_lc * pose.r;
            let dpsi = wrap_pi(m[(1, 0)].atan2(m[(0, 0)]) - pr.yaw_l) / PRIOR_YAW_SIGMA_RAD;
            c += dt * dt + dpsi * dpsi;
        }
        c
    }

    /// P3P on beacons `tri` ↔ blobs `bl`; among the solutions whose projection of beacon `miss`
    /// lies within the gate of its predicted pixel `pp_miss`, the one of least [`Self::cost`].
    #[allow(clippy::too_many_arguments)]
    fn three_blob(
        &mut self,
        p: &ExtractParams,
        tri: &[usize; 3],
        bl: &[usize; 3],
        miss: usize,
        pp_miss: &Vector2<f64>,
        size_px: f64,
        prior: Option<&Prior>,
    ) -> Option<Hypothesis> {
        let pts = [
            p.layout.beacons_b[tri[0]],
            p.layout.beacons_b[tri[1]],
            p.layout.beacons_b[tri[2]],
        ];
        let f = [
            self.bearings[bl[0]],
            self.bearings[bl[1]],
            self.bearings[bl[2]],
        ];
        self.p3p_calls += 1;
        let sols = p3p::solve(&pts, &f).ok()?;
        let gate = p.sigma_c4_px + 0.1 * size_px;
        let mut best: Option<Hypothesis> = None;
        for s in sols.as_slice() {
            if !plausible(s, &self.up_c, p.cos_max_tilt) {
                continue;
            }
            let Some(q) = p.intr.project(&s.apply(&p.layout.beacons_b[miss])) else {
                continue;
            };
            let e = (q - pp_miss).norm();
            let c = self.cost(p, s, e, prior);
            if e <= gate && best.is_none_or(|h| c < h.cost) {
                best = Some(Hypothesis {
                    pose: *s,
                    err_px: e,
                    cost: c,
                    blobs: [bl[0], bl[1], bl[2], usize::MAX],
                    n: 3,
                });
            }
        }
        best
    }

    /// The best P3P hypothesis for blobs `blobs[k]` ↔ beacons `k`: P3P on three of the four
    /// associations, each solution checked by the remaining one's reprojection error, over the
    /// four choices of the three (§5.1.1.1, L4384–4393: "three of the associations are fed into
    /// the P3P algorithm … the other associations are used to select the right solution"). Any
    /// single triple is ill-conditioned in attitude when its plane faces the camera (the tilt is
    /// then a second-order effect of foreshortening): b1–b3 do so when the marker is pitched 20°
    /// and seen from 8° above, where P3P on them alone gave ψ_ij errors of 14° at 1 m with
    /// 0.25 px noise. Among the solutions within σc4 the one of least [`Self::cost`] wins (the
    /// least check error without a tracker estimate, as printed); with `refine` every such
    /// solution is first refined on all four beacons ([`super::refine`]) and scored by its
    /// refined residual. None within σc4: the least check error is returned (and rejected by
    /// the caller).
    fn best_of_assignment(
        &mut self,
        p: &ExtractParams,
        img: &Image,
        blobs: &[usize; 4],
        prior: Option<&Prior>,
    ) -> Option<Hypothesis> {
        let mut best: Option<Hypothesis> = None;
        let mut best_any: Option<Hypothesis> = None;
        let pts4 = p.layout.beacons_b;
        let f4 = blobs.map(|b| self.bearings[b]);
        for miss in (0..4).rev() {
            let tri = TRIPLES[miss];
            let pts = tri.map(|k| pts4[k]);
            let f = tri.map(|k| f4[k]);
            self.p3p_calls += 1;
            let Ok(sols) = p3p::solve(&pts, &f) else {
                continue;
            };
            let check = img.blue[blobs[miss]].px;
            for s in sols.as_slice() {
                if !plausible(s, &self.up_c, p.cos_max_tilt) {
                    continue;
                }
                let Some(q) = p.intr.project(&s.apply(&pts4[miss])) else {
                    continue;
                };
                let e = (q - check).norm();
                let mut h = Hypothesis {
                    pose: *s,
                    err_px: e,
                    cost: f64::INFINITY,
                    blobs: *blobs,
                    n: 4,
                };
                if best_any.is_none_or(|b| e < b.err_px) {
                    best_any = Some(h);
                }
                if e > p.sigma_c4_px {
                    continue;
                }
                if p.refine {
                    let (r, ssd) = refine::refine(s, &pts4, &f4, p.intr.f_px);
                    if !plausible(&r, &self.up_c, p.cos_max_tilt) || !ssd.is_finite() {
                        continue;
                    }
                    h.pose = r;
                    // The refined residual spread over the four beacons' two residual degrees
                    // of freedom, in the units of the check error.
                    h.cost = self.cost(p, &r, (0.5 * ssd).sqrt(), prior);
                } else {
                    h.cost = self.cost(p, s, e, prior);
                }
                if best.is_none_or(|b| h.cost < b.cost) {
                    best = Some(h);
                }
            }
        }
        best.or(best_any)
    }

    /// Every 4-set of `self.search` (pruned by σc2, σc3), every association; the hypothesis of
    /// least cost within σc4. With a prediction (ROI search), hypotheses far from it are ignored.
    fn search_sets(
        &mut self,
        p: &ExtractParams,
        img: &Image,
        pred: Option<&Pose>,
        prior: Option<&Prior>,
    ) -> Option<Hypothesis> {
        let m = self.search.len();
        let mut best: Option<Hypothesis> = None;
        for a in 0..m {
            for b in a + 1..m {
                for c in b + 1..m {
                    for d in c + 1..m {
                        let set = [
                            self.search[a],
                            self.search[b],
                            self.search[c],
                            self.search[d],
                        ];
                        let px = set.map(|k| img.blue[k].px);
                        let area = set.map(|k| img.blue[k].area_px);
                        let (h1, h2) = pruning_metrics(&px, &area);
                        if h1 > p.sigma_c2 || h2 > p.sigma_c3 {
                            continue;
                        }
                        for perm in &PERMS {
                            // Blobs in the order of the beacons they are assigned to.
                            let mut blobs = [0usize; 4];
                            for k in 0..4 {
                                blobs[k] = set[perm[k]];
                            }
                            let Some(h) = self.best_of_assignment(p, img, &blobs, prior) else {
                                continue;
                            };
                            if h.err_px > p.sigma_c4_px {
                                continue;
                            }
                            if let Some(pr) = pred
                                && !same_marker(p, pr, &h.pose)
                            {
                                continue;
                            }
                            if best.is_none_or(|x| h.cost < x.cost) {
                                best = Some(h);
                            }
                        }
                    }
                }
            }
        }
        best
    }
}

/// Whether hypothesis `h` is the marker predicted at `pred`: its centre projects within the
/// predicted marker's image extent of the prediction's (the ROI of §5.1.1.1, L4401–4405: the
/// bearing is what the image measures well), at a range within 30 % (Eq 5.6's range error, up to
/// ≈ 0.5 m at 3.5 m with the 2.5 px camera, stays well inside). A gate on the 3-D distance alone
/// (0.3 m or 15 % of the range) rejected the noisy range of far markers and re-started them in
/// new slots, their IDs decoded anew.
fn same_marker(p: &ExtractParams, pred: &Pose, h: &Pose) -> bool {
    let (rp, rh) = (pred.t.norm(), h.t.norm());
    if (rh - rp).abs() > 0.3 * rp.max(0.5) {
        return false;
    }
    match (p.intr.project(&pred.t), p.intr.project(&h.t)) {
        (Some(a), Some(b)) => {
            let size_px = p.intr.f_px * p.layout.circumsphere_m / rp.max(0.1);
            (a - b).norm() < 8.0f64.max(size_px)
        }
        _ => false,
    }
}

/// A pose in front of the camera, at a sensible range, with the marker nearly upright.
#[inline]
fn plausible(s: &Pose, up_c: &Vector3<f64>, cos_max_tilt: f64) -> bool {
    s.t.x > 0.05 && s.t.norm() < 20.0 && (s.r * Vector3::z()).dot(up_c) >= cos_max_tilt
}

/// Predicted marker pose at `t_s`: constant camera-frame velocity, then the observer's rotation
/// over the interval (points turn by −ω·dt in the camera frame).
fn predict(slot: &MarkerSlot, t_s: f64, omega_c: &Vector3<f64>) -> Pose {
    let dt = (t_s - slot.last_t).max(0.0);
    let rd = Rotation3::new(-omega_c * dt);
    Pose {
        r: rd * slot.pose.r,
        t: rd * (slot.pose.t + slot.vel_c * dt),
    }
}

#[cfg(test)]
pub(crate) fn tests_perms() -> [[usize; 4]; 24] {
    PERMS
}
