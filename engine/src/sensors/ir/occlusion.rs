//! Line of sight of the IR rays (MODEL §6: beacon and receiver must see each other; propeller
//! interference, thesis §5.1.2.5, L6421, is the receiving side's rotor discs and lives in the RSS
//! generation). A beacon-to-station ray is blocked by the observer's own body and arms, the
//! marker's own body and arms, any other UAV standing between them, or an obstacle of the
//! course, through the shared [`World`](crate::world::World) (`IrSensor::with_world`), as for
//! every relative sensor.
//!
//! The receivers of a station lie within 5 cm of its centre, ≪ the ≥ 0.5 m ranges, so one ray
//! per station stands for its receivers [chosen]: 8 beacon-to-station rays per neighbour and
//! report. The shortcuts before the exact shape tests ([`QuadShape::blocks`]) only skip tests
//! whose answer they already know: the result is the same, bit for bit.

use super::IrSensor;
use super::geometry::{self, QuadShape, seg_point_dist2};
use crate::dynamics::QuadState;
use nalgebra::Vector3;

/// Own-body clearance of station `st`: a ray from the station centre `c` that leaves towards
/// the body's side (down from a station facing up) with horizontal run `h` and drop `|v_z|`
/// cannot touch the body or the arms when `h² > k v_z²`, with
/// `k = max(((bound_r + ρ) / (z_c − z_hi))², ((body_r + ρ) / (z_c − body_r))²)` (ρ = |c_xy|, z
/// measured towards the facing side, z_hi the top of the arm slab): such a ray reaches the
/// arm slab more than `bound_r` and the height `body_r` more than `body_r` horizontally from
/// the body axis, so it stays outside both the arms' bounding cylinder and the body sphere —
/// exactly the cases where [`QuadShape::blocks`] returns false. It only skips that test (the
/// answer is the same); a 1e-6 relative margin keeps rays at the boundary on the exact test.
/// ∞ (never shallow) when the station does not stand clear of the body on its facing side.
pub(super) fn own_clearance(shape: &QuadShape, st: &geometry::Station) -> f64 {
    let (z, top) = if st.facing > 0.0 {
        (st.centre_b.z, shape.arm_slab.1)
    } else if st.facing < 0.0 {
        (-st.centre_b.z, -shape.arm_slab.0)
    } else {
        return f64::INFINITY;
    };
    let rho = st.centre_b.xy().norm();
    if !(z > top && z > shape.body_r) {
        return f64::INFINITY;
    }
    let k_arms = ((shape.bound_r + rho) / (z - top)).powi(2);
    let k_body = ((shape.body_r + rho) / (z - shape.body_r)).powi(2);
    k_arms.max(k_body) * (1.0 + 1e-6)
}

impl IrSensor {
    /// Whether the ray from beacon position `pb` (B_i) of marker j to station point `ps` (B_i)
    /// is blocked by i's or j's body, another UAV or an obstacle. `m` is the beacon (of the truth);
    /// `ps_w` and `ps_j` are the station point in the world frame and in B_j
    /// ([`Self::station_points`]), which depend on the station only, not on the beacon.
    #[inline]
    // Inner loop of the per-report hot path (every beacon-station ray): the arguments stay in
    // registers, where a struct of them would be re-borrowed per call.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn blocked(
        &self,
        states: &[QuadState],
        i: usize,
        occluders: &[usize],
        pb: &Vector3<f64>,
        station: usize,
        ps_w: &Vector3<f64>,
        ps_j: &Vector3<f64>,
        m: usize,
    ) -> bool {
        let st = &self.truth.stations[station];
        let ps = &st.centre_b;
        // Own body: all of it lies on the other side of a station from where it faces, so a
        // ray arriving from the facing side cannot touch it; nor can a ray arriving from the
        // other side at a shallow slope (`own_clearance`: one comparison, no division).
        if (pb.z - ps.z) * st.facing < 0.0 || st.facing == 0.0 {
            let v = pb - ps;
            let shallow = v.x * v.x + v.y * v.y > self.own_clear[station] * (v.z * v.z);
            if !shallow && self.shape.blocks(pb, ps) {
                return true;
            }
        }
        let si = &states[i];
        // Target's body, in B_j: a ray leaving outward from the arm tip cannot re-enter it,
        // nor can one leaving outside the beacon's shadow cone (about half of the inward ones);
        // the rest meet the beacon's own arm first when they meet an arm.
        let beacon = &self.truth.beacons[m];
        let dir = ps_j - beacon.pos_b;
        if dir.x * beacon.heading_b.x + dir.y * beacon.heading_b.y < 0.0
            && !self.target_cone[m].clears(&dir)
            && self.shape.blocks_from_arm(&beacon.pos_b, ps_j, m % 4)
        {
            return true;
        }
        if occluders.is_empty() && self.world.is_empty() {
            return false;
        }
        let pb_w = si.pos_w + si.q_wb * pb;
        for &k in occluders {
            if self.occluder_blocks(&states[k], &pb_w, ps_w) {
                return true;
            }
        }
        !self.world.is_empty() && self.world.blocked(&pb_w, ps_w)
    }

    /// Whether UAV `sk`'s body or arms block the ray `[pb_w, ps_w]` (world frame).
    ///
    /// Its shapes lie within `bound_r` of its centre, and a distance does not change with the
    /// frame: a ray passing farther than that in the world frame is rejected by
    /// [`QuadShape::blocks`]' first test in B_k, so neither point is rotated into B_k (most
    /// rays pass an occluder candidate at a distance). The 1e-6 relative margin covers the
    /// rounding of the two frames.
    #[inline]
    pub(super) fn occluder_blocks(
        &self,
        sk: &QuadState,
        pb_w: &Vector3<f64>,
        ps_w: &Vector3<f64>,
    ) -> bool {
        let reach2 = self.shape.bound_r * self.shape.bound_r * (1.0 + 1e-6);
        if seg_point_dist2(pb_w, ps_w, &sk.pos_w) > reach2 {
            return false;
        }
        let a = sk.q_wb.inverse_transform_vector(&(pb_w - sk.pos_w));
        let b = sk.q_wb.inverse_transform_vector(&(ps_w - sk.pos_w));
        self.shape.blocks(&a, &b)
    }

    /// Station point `ps` (B_i) in the world frame and in B_j, for [`Self::blocked`].
    #[inline]
    pub(super) fn station_points(
        si: &QuadState,
        sj: &QuadState,
        ps: &Vector3<f64>,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let ps_w = si.pos_w + si.q_wb * ps;
        (ps_w, Self::station_in_j(sj, &ps_w))
    }

    /// World point `ps_w` in B_j.
    #[inline]
    pub(super) fn station_in_j(sj: &QuadState, ps_w: &Vector3<f64>) -> Vector3<f64> {
        sj.q_wb.inverse_transform_vector(&(ps_w - sj.pos_w))
    }

    /// The distance from a pair's segment within which another UAV's shapes can reach a ray of
    /// the pair \[m\] \[chosen: the bounding radius plus 0.15 m, which covers the markers' and
    /// stations' extents about the centres the segment joins\].
    #[inline]
    pub(super) fn occlusion_margin_m(&self) -> f64 {
        self.shape.bound_r + 0.15
    }

    /// The UAVs that may stand between observer i and a marker it measures, ascending, from
    /// its `candidates` (ascending; they span [`RelativeSensor::candidate_range_m`], ≥ the
    /// range plus the occlusion margin): those within that distance of i, since whatever is
    /// within the margin of a segment from i to a marker in range is.
    ///
    /// [`RelativeSensor::candidate_range_m`]: crate::sensors::RelativeSensor::candidate_range_m
    pub(super) fn occluder_pool(&mut self, states: &[QuadState], i: usize, candidates: &[usize]) {
        let r = reach_m(self.max_range_m, self.occlusion_margin_m());
        let pool = &mut self.scratch.occ_pool;
        pool.clear();
        if !self.los {
            return;
        }
        debug_assert!(candidates.is_sorted(), "candidates ascending");
        let pi = &states[i].pos_w;
        pool.extend(
            candidates
                .iter()
                .copied()
                .filter(|&k| k != i && (states[k].pos_w - pi).norm_squared() <= r * r),
        );
    }

    /// UAVs other than i, j that could stand between them, ascending, from the report's
    /// [`Self::occluder_pool`].
    #[inline]
    pub(super) fn collect_occluders(&mut self, states: &[QuadState], i: usize, j: usize) {
        self.scratch.occluders.clear();
        if !self.los {
            return;
        }
        let margin = self.occlusion_margin_m();
        let (pi, pj) = (&states[i].pos_w, &states[j].pos_w);
        let pool = &self.scratch.occ_pool;
        self.scratch.occluders.extend(
            pool.iter()
                .copied()
                .filter(|&k| k != j && seg_point_dist2(pi, pj, &states[k].pos_w) < margin * margin),
        );
    }
}

/// The radius about a point of a segment that holds every point within `margin` of the segment,
/// when its farthest end is `len` from it \[m\] (a relative 1e-9 and 1 nm more, so rounding never drops one).
#[inline]
pub(super) fn reach_m(len: f64, margin: f64) -> f64 {
    (len + margin) * (1.0 + 1e-9) + 1e-9
}

/// The UAVs that may occlude one pair in [`IrSensor::detectable`] (`&self`, so no scratch): the
/// 8 lowest ids, ascending — at most a handful of bodies fit within the margin of a segment.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Occluders {
    ids: [usize; 8],
    n: usize,
}

impl Occluders {
    /// Inserts `k` in order; beyond 8 the highest id is dropped (what a pass in ascending
    /// order that stops at 8 would keep).
    #[inline]
    pub(super) fn insert(&mut self, k: usize) {
        let cap = self.ids.len();
        let pos = self.ids[..self.n].partition_point(|&x| x < k);
        if pos == cap {
            return;
        }
        let end = self.n.min(cap - 1);
        self.ids.copy_within(pos..end, pos + 1);
        self.ids[pos] = k;
        self.n = (self.n + 1).min(cap);
    }

    /// The kept ids, ascending.
    #[inline]
    pub(super) fn ids(&self) -> &[usize] {
        &self.ids[..self.n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::QuadrotorConfig;
    use crate::rng::{Purpose, stream};
    use crate::sensors::ir::config::IrConfig;
    use nalgebra::UnitQuaternion;
    use rand::RngExt;

    #[test]
    fn occluder_prefilter_agrees_with_the_body_frame_test() {
        let s = IrSensor::new(
            &IrConfig::default(),
            10.0,
            1000,
            &QuadrotorConfig::default(),
            3,
        );
        let mut rng = stream(11, 0, Purpose::RelativeSensor);
        let (mut near, mut hit, mut far) = (0, 0, 0);
        for _ in 0..50_000 {
            // An occluder tilted up to ~20° at a random place of a course, and a ray from a
            // point about 1.5 m away passing it at up to 0.4 m.
            let mut u = || rng.random::<f64>() - 0.5;
            let pos = Vector3::new(40.0 * u(), 40.0 * u(), 5.0 + 4.0 * u());
            let q = UnitQuaternion::from_euler_angles(0.7 * u(), 0.7 * u(), 7.0 * u());
            let mut sk = QuadState::at_rest(pos, 0.0);
            sk.q_wb = q;
            let dir = Vector3::new(u(), u(), 0.3 * u()).normalize();
            let side = Vector3::new(u(), u(), u()) * 0.8;
            let pb_w = pos - dir * (0.3 + 1.5 * (u() + 0.5)) + side;
            let ps_w = pos + dir * (0.3 + 1.5 * (u() + 0.5)) + side * (u() + 0.5);
            let a = q.inverse_transform_vector(&(pb_w - pos));
            let b = q.inverse_transform_vector(&(ps_w - pos));
            let exact = s.shape.blocks(&a, &b);
            assert_eq!(s.occluder_blocks(&sk, &pb_w, &ps_w), exact);
            let d2 = seg_point_dist2(&pb_w, &ps_w, &pos);
            if d2 > s.shape.bound_r * s.shape.bound_r * (1.0 + 1e-6) {
                far += 1;
            } else if exact {
                hit += 1;
            } else {
                near += 1;
            }
        }
        assert!(
            far > 10_000 && hit > 1_000 && near > 1_000,
            "{far} far, {hit} hit, {near} near"
        );
    }
}
