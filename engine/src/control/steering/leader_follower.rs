//! Hierarchical leader-follower, thesis §7.2.4 (L10486) as MODEL §8 reads it.
//!
//! - Hop groups: L(k) = the UAVs at k−1 hops from the formation front L1 in the designed graph
//!   (G_S = G_F); [`hop_groups`] returns the hop count k−1 per UAV.
//! - Weights: every weight from a UAV in L(k) to a designed neighbour in L(k−1) is 1; its other
//!   weights keep 1/N_i (N_i = the designed neighbours currently tracked, §6.1.1); the leader's
//!   weights L_1j are 0 (it follows only the external command).
//! - A UAV's "leader" for the lost-leader trigger (§6.1.1) is its upstream group: its designed
//!   neighbours in L(k−1) ([`upstream`]).
//!
//! Weights enter the laws of `formation`/`aperture` as `NeighbourEstimate::weight`; with the
//! hierarchy Σ_j L_ij may exceed 1 (as in the thesis).

use crate::control::formation::{FormationSpec, NeighbourEstimate};

/// Hop count (k − 1) of every UAV from `front` in the designed graph, by breadth-first search;
/// `usize::MAX` for a UAV not connected to the front.
pub fn hop_groups(spec: &FormationSpec, front: usize) -> Vec<usize> {
    let n = spec.n();
    let mut hops = vec![usize::MAX; n];
    if front >= n {
        return hops;
    }
    let mut queue = std::collections::VecDeque::with_capacity(n);
    hops[front] = 0;
    queue.push_back(front);
    while let Some(i) = queue.pop_front() {
        for &j in &spec.neighbours[i] {
            if hops[j] == usize::MAX {
                hops[j] = hops[i] + 1;
                queue.push_back(j);
            }
        }
    }
    hops
}

/// Hierarchical weight L_ij for UAV `i` and neighbour `j` when `n_tracked` designed neighbours
/// are tracked: 0 for the front (hop 0) and for a non-designed j; 1 when j is one hop nearer the
/// front; 1/N_i otherwise. Allocation-free (per-step use).
#[inline]
pub fn hierarchical_weight(
    spec: &FormationSpec,
    groups: &[usize],
    i: usize,
    j: usize,
    n_tracked: usize,
) -> f64 {
    if groups[i] == 0 || n_tracked == 0 || !spec.is_neighbour(i, j) {
        return 0.0;
    }
    if groups[j] != usize::MAX && groups[j] + 1 == groups[i] {
        1.0
    } else {
        1.0 / n_tracked as f64
    }
}

/// Hierarchical weights for the tracked neighbours `tracked` of UAV `i` (same order). N_i counts
/// the tracked designed neighbours.
pub fn hierarchical_weights(
    spec: &FormationSpec,
    groups: &[usize],
    i: usize,
    tracked: &[usize],
) -> Vec<f64> {
    let n = tracked.iter().filter(|&&j| spec.is_neighbour(i, j)).count();
    tracked
        .iter()
        .map(|&j| hierarchical_weight(spec, groups, i, j, n))
        .collect()
}

/// Sets `weight` of every entry of `nbrs` (UAV i's tracked neighbours) to its hierarchical value
/// in place: the per-step form of [`hierarchical_weights`].
pub fn apply_hierarchical_weights(
    spec: &FormationSpec,
    groups: &[usize],
    i: usize,
    nbrs: &mut [NeighbourEstimate],
) {
    let n = nbrs.iter().filter(|nb| spec.is_neighbour(i, nb.id)).count();
    for nb in nbrs.iter_mut() {
        nb.weight = hierarchical_weight(spec, groups, i, nb.id, n);
    }
}

/// UAV `i`'s upstream group: its designed neighbours one hop nearer the front (empty for the
/// front itself and for a UAV not connected to it). Losing all of them is the lost-leader
/// trigger of §6.1.1.
pub fn upstream(spec: &FormationSpec, groups: &[usize], i: usize) -> Vec<usize> {
    if groups[i] == 0 || groups[i] == usize::MAX {
        return Vec::new();
    }
    spec.neighbours[i]
        .iter()
        .copied()
        .filter(|&j| groups[j] + 1 == groups[i])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::{FormationConfig, GraphKind};
    use nalgebra::{Vector2, Vector3};

    fn ring(n: usize) -> FormationSpec {
        FormationSpec::from_config(&FormationConfig {
            n_uav: n,
            graph: GraphKind::Ring,
            ..Default::default()
        })
    }

    #[test]
    fn square_ring_groups_weights_upstream() {
        // Ring 0–1–2–3–0 with front 0: L1 = {0}, L2 = {1, 3}, L3 = {2}.
        let s = ring(4);
        let g = hop_groups(&s, 0);
        assert_eq!(g, vec![0, 1, 2, 1]);
        assert_eq!(upstream(&s, &g, 0), Vec::<usize>::new());
        assert_eq!(upstream(&s, &g, 1), vec![0]);
        assert_eq!(upstream(&s, &g, 2), vec![1, 3]);
        // Leader: all zero. UAV 1: weight 1 to the leader, 1/2 to UAV 2. UAV 2: 1 to both.
        assert_eq!(hierarchical_weights(&s, &g, 0, &[1, 3]), vec![0.0, 0.0]);
        assert_eq!(hierarchical_weights(&s, &g, 1, &[0, 2]), vec![1.0, 0.5]);
        assert_eq!(hierarchical_weights(&s, &g, 2, &[1, 3]), vec![1.0, 1.0]);
        // UAV 1 lost UAV 2: N_i = 1; a non-designed detection gets 0.
        assert_eq!(hierarchical_weights(&s, &g, 1, &[0, 3]), vec![1.0, 0.0]);
        // The §7.2.1 square graph (edges 0–1, 2–3, 0–2, 1–3) with front 0.
        let mut f = s.clone();
        f.neighbours = vec![vec![1, 2], vec![0, 3], vec![0, 3], vec![1, 2]];
        let g = hop_groups(&f, 0);
        assert_eq!(g, vec![0, 1, 1, 2]);
        assert_eq!(upstream(&f, &g, 3), vec![1, 2]);
        assert_eq!(hierarchical_weights(&f, &g, 1, &[0, 3]), vec![1.0, 0.5]);
    }

    #[test]
    fn six_uav_lattice_groups() {
        // A 6-UAV triangular patch (two rows: 0 at the front, 1 2 behind, 3 4 5 last), designed
        // edges between lattice neighbours only.
        let mut s = ring(6);
        let a = 1.7;
        let h = a * 3f64.sqrt() / 2.0;
        s.pos_f = vec![
            Vector2::new(h, 0.0),
            Vector2::new(0.0, a / 2.0),
            Vector2::new(0.0, -a / 2.0),
            Vector2::new(-h, a),
            Vector2::new(-h, 0.0),
            Vector2::new(-h, -a),
        ];
        s.neighbours = vec![
            vec![1, 2],
            vec![0, 2, 3, 4],
            vec![0, 1, 4, 5],
            vec![1, 4],
            vec![1, 2, 3, 5],
            vec![2, 4],
        ];
        for (i, j) in s.edges() {
            assert!((s.desired_range(i, j) - a).abs() < 1e-9, "{i}-{j}");
        }
        let g = hop_groups(&s, 0);
        assert_eq!(g, vec![0, 1, 1, 2, 2, 2]);
        assert_eq!(upstream(&s, &g, 4), vec![1, 2]);
        assert_eq!(upstream(&s, &g, 3), vec![1]);
        assert_eq!(upstream(&s, &g, 1), vec![0]);
        // UAV 1: 1 to the front, 1/4 to its same-group and downstream neighbours.
        assert_eq!(
            hierarchical_weights(&s, &g, 1, &[0, 2, 3, 4]),
            vec![1.0, 0.25, 0.25, 0.25]
        );
        // UAV 4: 1 to UAVs 1 and 2, 1/4 to 3 and 5.
        assert_eq!(
            hierarchical_weights(&s, &g, 4, &[1, 2, 3, 5]),
            vec![1.0, 1.0, 0.25, 0.25]
        );
        // In place on estimates.
        let mut nbrs: Vec<NeighbourEstimate> = [2, 4]
            .iter()
            .map(|&id| NeighbourEstimate {
                id,
                rel_pos_l: Vector3::zeros(),
                rel_vel_l: Vector3::zeros(),
                rel_yaw: 0.0,
                weight: 0.0,
            })
            .collect();
        apply_hierarchical_weights(&s, &g, 5, &mut nbrs);
        assert_eq!(
            nbrs.iter().map(|n| n.weight).collect::<Vec<_>>(),
            vec![1.0, 0.5]
        );
        // A front that is disconnected from a UAV leaves it unreachable.
        s.neighbours = vec![vec![1], vec![0], vec![], vec![], vec![], vec![]];
        let g = hop_groups(&s, 0);
        assert_eq!(g[3], usize::MAX);
        assert!(upstream(&s, &g, 3).is_empty());
        assert_eq!(hierarchical_weight(&s, &g, 1, 0, 1), 1.0);
    }
}
