//! The one spatial index every pairwise part of a step shares: a uniform horizontal grid over the
//! UAVs' positions, rebuilt from the true states whenever they are read (a capture, a metrics
//! sample), with cells as wide as the largest range any pairwise test asks about (the sensing or
//! interference range; the collision distance is smaller).
//!
//! Why a sorted grid rather than a hash table: the cells are keyed row-major (row, column) and the
//! UAVs sorted by (key, id), so one row of a query's 3 × 3 block of cells is one contiguous run
//! of the sorted array, found by two binary searches. A query therefore touches exactly the UAVs
//! in the cells around the point, never one hashed into the same bucket from far away — which is
//! what the far-away test below asserts. Rebuilding is a sort of N (key, id) pairs in a buffer
//! allocated once, so the step allocates nothing and its work is O(N log N) for the build and
//! O(neighbours in range) per query, whatever the formation's size or spread. Heights are not
//! binned: flat formations (MODEL §9) make the horizontal grid the one that separates UAVs, and
//! every query's exact test is on the 3-D distance.

use nalgebra::Vector3;
use std::cell::Cell;

/// Tests only: a watch on a region of space. Every distance test of a pairwise part — the
/// index's own, and the segment tests of line of sight (`math::geom::point_segment_dist2`, which
/// the IR occluders and the camera's occluders go through) — reports the point it tests, and
/// the far-away tests assert none fell in the watched region. A pass over every UAV would test
/// the far one's position there; a pass over the index's neighbours never does.
#[cfg(test)]
pub(crate) mod spy {
    use nalgebra::Vector3;
    use std::cell::Cell;
    thread_local! {
        static WATCH: Cell<Option<(Vector3<f64>, f64)>> = const { Cell::new(None) };
        static HITS: Cell<u64> = const { Cell::new(0) };
    }
    /// Watches the ball of `radius_m` about `c` (this thread), hits reset.
    pub(crate) fn watch(c: Vector3<f64>, radius_m: f64) {
        WATCH.set(Some((c, radius_m)));
        HITS.set(0);
    }
    /// Stops watching; returns the hits.
    pub(crate) fn unwatch() -> u64 {
        WATCH.set(None);
        HITS.get()
    }
    /// A distance test of point `p`.
    #[inline]
    pub(crate) fn touch(p: &Vector3<f64>) {
        if let Some((c, r)) = WATCH.get()
            && (p - c).norm_squared() <= r * r
        {
            HITS.set(HITS.get() + 1);
        }
    }
}

/// Offset that keeps cell coordinates non-negative in the key (±2³¹ cells: ±6·10⁹ m at 3 m).
const BIAS: i64 = 1 << 31;

/// One point in the grid.
#[derive(Clone, Copy, Debug)]
struct Entry {
    key: u64,
    id: u32,
    p: Vector3<f64>,
}

/// A uniform horizontal grid of cell width `cell_m` over a set of points, rebuilt in place.
#[derive(Clone, Debug)]
pub struct SpatialGrid {
    /// Cell width \[m\] \[chosen: the largest range queried, so a query of radius ≤ `cell_m`
    /// needs only the 3 × 3 cells around the point\].
    cell_m: f64,
    inv_cell: f64,
    /// The grid's contents sorted by (cell key, id), each with its position (copied at
    /// rebuild, so a query's distance tests read one contiguous run of memory).
    entries: Vec<Entry>,
    /// UAVs whose distance the last query tested (what the far-away test inspects).
    visited: Cell<usize>,
    /// Tests only: per id, how many queries *from another point* tested its distance (the
    /// far-away tests assert a distant UAV's count stays 0 through whole steps).
    #[cfg(test)]
    visits: std::cell::RefCell<Vec<u32>>,
}

impl SpatialGrid {
    /// An empty grid of cells `cell_m` wide, with room for `capacity` points.
    pub fn new(cell_m: f64, capacity: usize) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 1e-3 {
            cell_m
        } else {
            1.0
        };
        Self {
            cell_m,
            inv_cell: 1.0 / cell_m,
            entries: Vec::with_capacity(capacity),
            visited: Cell::new(0),
            #[cfg(test)]
            visits: std::cell::RefCell::new(Vec::new()),
        }
    }

    /// Cell width \[m\].
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// Cell coordinates of a horizontal position (non-finite positions fall in cell (0, 0);
    /// `Simulation::step` ends such a run anyway).
    #[inline]
    fn cell(&self, x: f64, y: f64) -> (i64, i64) {
        let c = |v: f64| {
            let k = (v * self.inv_cell).floor();
            if k.is_finite() {
                (k as i64).clamp(-BIAS + 2, BIAS - 2)
            } else {
                0
            }
        };
        (c(x), c(y))
    }

    /// Row-major key of cell (cx, cy).
    #[inline]
    fn key(cx: i64, cy: i64) -> u64 {
        (((cy + BIAS) as u64) << 32) | (cx + BIAS) as u64
    }

    /// Rebuilds the grid from `points` (ids = their indices).
    pub fn rebuild<'a>(&mut self, points: impl IntoIterator<Item = &'a Vector3<f64>>) {
        self.entries.clear();
        for (id, p) in points.into_iter().enumerate() {
            let (cx, cy) = self.cell(p.x, p.y);
            self.entries.push(Entry {
                key: Self::key(cx, cy),
                id: id as u32,
                p: *p,
            });
        }
        // Ties by id: the cell's UAVs in ascending order, whatever order they came in.
        self.entries.sort_unstable_by_key(|e| (e.key, e.id));
    }

    /// Number of points in the grid.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the grid holds no point.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Calls `f(j)` for every point `j` within `radius_m` of `p` in 3-D, except `skip`; visits
    /// only the cells that can hold such points. The order is by cell, then id: sort the ids if
    /// a caller needs them ascending.
    pub fn for_each_within(
        &self,
        p: &Vector3<f64>,
        radius_m: f64,
        skip: usize,
        mut f: impl FnMut(usize),
    ) {
        let r2 = radius_m * radius_m;
        // The cells the query's bounding square overlaps: a query narrower than a cell visits
        // one to four of them, a query of a cell's radius 3 × 3.
        // (Padded by a relative 1e-12 and 1 nm, so rounding at a cell border never drops a
        // point at the query's exact radius.)
        let pad = radius_m * (1.0 + 1e-12) + 1e-9;
        let (x0, y0) = self.cell(p.x - pad, p.y - pad);
        let (x1, y1) = self.cell(p.x + pad, p.y + pad);
        let mut visited = 0;
        for cy in y0..=y1 {
            let lo = Self::key(x0, cy);
            let hi = Self::key(x1, cy);
            let a = self.entries.partition_point(|e| e.key < lo);
            let b = a + self.entries[a..].partition_point(|e| e.key <= hi);
            for e in &self.entries[a..b] {
                let j = e.id as usize;
                if j == skip {
                    continue;
                }
                visited += 1;
                #[cfg(test)]
                {
                    let mut v = self.visits.borrow_mut();
                    if v.len() <= j {
                        v.resize(j + 1, 0);
                    }
                    v[j] += 1;
                    spy::touch(&e.p);
                }
                if (e.p - p).norm_squared() <= r2 {
                    f(j);
                }
            }
        }
        self.visited.set(visited);
    }

    /// The ids within `radius_m` of `p` (except `skip`), ascending, into `out` (cleared first).
    pub fn within_sorted(
        &self,
        p: &Vector3<f64>,
        radius_m: f64,
        skip: usize,
        out: &mut Vec<usize>,
    ) {
        out.clear();
        self.for_each_within(p, radius_m, skip, |j| out.push(j));
        out.sort_unstable();
    }

    /// How many points the last query tested the distance of (the work a query did).
    pub fn last_visited(&self) -> usize {
        self.visited.get()
    }

    /// Tests only: how many queries tested point `id`'s distance since the grid was made.
    #[cfg(test)]
    pub(crate) fn visits_of(&self, id: usize) -> u32 {
        self.visits.borrow().get(id).copied().unwrap_or(0)
    }

    /// A grid of cells `cell_m` wide over the positions of `states` (tests, benches and
    /// characterisation harnesses that call a sensor outside a [`Simulation`](crate::sim::Simulation)).
    pub fn of_states(states: &[crate::dynamics::QuadState], cell_m: f64) -> Self {
        let mut g = Self::new(cell_m, states.len());
        g.rebuild(states.iter().map(|s| &s.pos_w));
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 30 × 30 lattice 1.7 m apart plus one UAV 200 m away.
    fn points() -> Vec<Vector3<f64>> {
        let mut v: Vec<_> = (0..900)
            .map(|k| Vector3::new(1.7 * (k % 30) as f64, 1.7 * (k / 30) as f64, 1.0))
            .collect();
        v.push(Vector3::new(200.0, 200.0, 1.0));
        v
    }

    #[test]
    fn queries_match_brute_force_in_ascending_order() {
        let p = points();
        let mut g = SpatialGrid::new(3.0, p.len());
        g.rebuild(&p);
        let mut out = Vec::new();
        for i in [0usize, 17, 455, 899, 900] {
            for r in [1.0, 2.9, 3.0, 5.5] {
                g.within_sorted(&p[i], r, i, &mut out);
                let brute: Vec<usize> = (0..p.len())
                    .filter(|&j| j != i && (p[j] - p[i]).norm_squared() <= r * r)
                    .collect();
                assert_eq!(out, brute, "i = {i}, r = {r}");
            }
        }
    }

    #[test]
    fn a_far_away_uav_is_never_visited_and_work_is_bounded_by_range() {
        let p = points();
        let mut g = SpatialGrid::new(3.0, p.len());
        g.rebuild(&p);
        let far = 900;
        let mut max_visited = 0;
        for i in 0..900 {
            g.for_each_within(&p[i], 3.0, i, |j| {
                assert_ne!(j, far, "UAV {far} is 200 m from {i}");
            });
            // The 3 × 3 cells of 3 m around a 1.7 m lattice hold at most 36 UAVs: never the
            // 900 of a brute-force pass, nor the far one.
            max_visited = max_visited.max(g.last_visited());
        }
        assert!(max_visited <= 36, "visited {max_visited}");
        // The far UAV's own query visits nobody: its cells are empty.
        g.for_each_within(&p[far], 3.0, far, |_| panic!("nobody is near"));
        assert_eq!(g.last_visited(), 0);
    }

    /// A 1000-UAV hexagonal patch flies a step at a time with tracks only for designed
    /// neighbours, and every UAV's range query through the simulation's index visits its
    /// neighbourhood, never the formation.
    #[test]
    fn a_thousand_uav_run_keeps_sparse_tracks_and_local_queries() {
        use crate::config::{GraphKind, ScenarioConfig, Shape, StartKind};
        use crate::sim::Simulation;
        let mut cfg = ScenarioConfig::default();
        cfg.formation.n_uav = 1000;
        cfg.formation.shape = Shape::Hexagon;
        cfg.formation.graph = GraphKind::Nearest;
        cfg.formation.edge_m = 1.7;
        cfg.formation.start = StartKind::Formation;
        let mut sim = Simulation::new(&cfg, 3).unwrap();
        for _ in 0..40 {
            sim.step().unwrap();
        }
        assert!(sim.vehicles().iter().all(|v| v.tracker.n_ids() <= 6));
        let mut max_visited = 0;
        for i in 0..1000 {
            let mut near = 0;
            sim.for_each_near(i, 3.0, |_| near += 1);
            // ≈ 12 UAVs within 3 m in a 1.7 m lattice.
            assert!(near <= 18, "UAV {i}: {near} within 3 m");
            max_visited = max_visited.max(sim.index().last_visited());
        }
        assert!(max_visited < 60, "visited {max_visited} of 1000");
    }

    /// With the IR system and with the camera, a UAV placed 200 m from a 30-UAV patch is never
    /// visited by any pairwise part of the steps — the capture's candidates, the channel, the
    /// occluders of every measured pair, the break metric's detectability of every designed
    /// edge (both ways, the far UAV's included) and the collision pairs — while the patch's
    /// UAVs are visited and see each other.
    #[test]
    fn a_far_away_uav_is_never_visited_by_any_pairwise_part() {
        use crate::config::{GraphKind, ScenarioConfig, Shape, StartKind};
        use crate::sensors::config::SensorKind;
        use crate::sim::Simulation;
        for kind in [SensorKind::Ir, SensorKind::Camera] {
            let mut cfg = ScenarioConfig::default();
            cfg.formation.n_uav = 30;
            cfg.formation.shape = Shape::Hexagon;
            cfg.formation.graph = GraphKind::Nearest;
            cfg.formation.edge_m = 1.7;
            cfg.formation.start = StartKind::Formation;
            cfg.sensor.kind = kind;
            let mut sim = Simulation::new(&cfg, 3).unwrap();
            let far = 29;
            assert!(sim.spec().edges().any(|(a, b)| a == far || b == far));
            sim.place(far, Vector3::new(200.0, 200.0, 1.0));
            spy::watch(Vector3::new(200.0, 200.0, 1.0), 50.0);
            let (mut detected, mut asked) = (0, 0);
            for _ in 0..60 {
                sim.step().unwrap();
                let edges: Vec<_> = sim.spec().edges().collect();
                for (a, b) in edges {
                    detected += sim.detectable(a, b) as usize + sim.detectable(b, a) as usize;
                    asked += 2;
                }
                for i in 0..30 {
                    sim.for_each_near(i, 0.3, |_| {});
                }
            }
            let g = sim.index();
            assert_eq!(
                spy::unwatch(),
                0,
                "{kind:?}: a distance test of the far UAV"
            );
            assert_eq!(g.visits_of(far), 0, "{kind:?}: the far UAV was visited");
            assert!(
                (0..29).all(|i| g.visits_of(i) > 0),
                "{kind:?}: every patch UAV is visited"
            );
            assert!(
                detected > asked / 10,
                "{kind:?}: {detected} of {asked} edges detectable"
            );
        }
    }

    #[test]
    fn negative_coordinates_and_cell_borders() {
        let p = vec![
            Vector3::new(-0.01, 0.0, 0.0),
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::new(-2.99, -2.99, 0.0),
            Vector3::new(5.99, 0.0, 0.0),
        ];
        let mut g = SpatialGrid::new(3.0, 4);
        g.rebuild(&p);
        let mut out = Vec::new();
        g.within_sorted(&p[0], 4.3, 0, &mut out);
        assert_eq!(out, vec![1, 2]);
        // A radius beyond the cell width widens the block of cells.
        g.within_sorted(&p[0], 6.5, 0, &mut out);
        assert_eq!(out, vec![1, 2, 3]);
    }
}
