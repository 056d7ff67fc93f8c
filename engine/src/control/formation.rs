//! Formation specification and the baseline formation controller, §4.2.2 Eqs 4.9–4.13 with the
//! yaw law 4.11 and Laplacian weights L_ij = 1/N_i (thesis §7.2.4, L10418).
//!
//! Signs follow MODEL.md §0/§7 (the printed 4.7/4.9 and 4.11 are reversed with respect to the
//! definitions z_ij = z_j − z_i, β_ij = atan2 of x_ij in L_i):
//! - 4.9  `a_z = k_p Σ L_ij (z_ij − z_ij,d) + k_v Σ L_ij v_ij,z`  (a neighbour higher than desired
//!   pulls i up),
//! - 4.10 `a_h = k_p Σ r_ij L_ij (e_ij − e_ij,d) + k_v Σ L_ij v_ij,h`,
//! - 4.11 `ω_z = k_ψ Σ c_ij L_ij (β_ij − β_ij,d)` (a neighbour further left than desired turns i
//!   left),
//! - 4.12/4.13 own height and velocity tracking.
//!
//! The laws take only what UAV i has on board: its own estimates and its tracked neighbours'
//! relative states in its flying frame L_i. Only designed neighbours enter (MODEL §7).
//!
//! The `[formation]` section ([`FormationConfig`]: size, shape, graph, headings, start placement)
//! lives here, beside the [`FormationSpec`] built from it.

use super::config::ControlConfig;
use crate::issue::ConfigIssue;
use crate::math::wrap_pi;
use nalgebra::{Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// Named formation shapes (desired positions in the formation frame).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Shape {
    /// UAVs on a line along the formation y axis, `edge_m` apart.
    Line,
    /// Equilateral triangle of side `edge_m` (N = 3 only).
    Triangle,
    /// Square of side `edge_m` (N = 4 only).
    Square,
    /// Regular N-gon of side `edge_m` (any N ≥ 2).
    Polygon,
    /// The §7.2.4 formations (Fig 7.19a, not given numerically; our reading): an arrowhead on a
    /// triangular lattice of spacing `edge_m`, filled row by row from the front (row r has r
    /// places; within a row, centre-out, left before right). Rows are the hop groups L(k); with
    /// `graph = "nearest"` the designed edges are the lattice neighbours, so every N ≥ 3 is
    /// triangulated (rigid) and, beyond 3, not complete. Any N works.
    Lattice,
    /// A filled hexagonal patch on the triangular lattice of spacing `edge_m` (beyond the thesis's
    /// sizes, for large N): the N lattice places nearest the centre, ring after ring (a partial
    /// outer ring filled by angle from the front). UAV 0 is the front (furthest along +x), the
    /// others numbered from the front back; with `graph = "nearest"` the designed edges are the
    /// lattice neighbours (triangulated, rigid; ≤ 6 per UAV). Any N works.
    Hexagon,
    /// A square grid of spacing `edge_m`, ⌈√N⌉ columns across the formation's y axis, rows
    /// filled from the front (each row centre-out, left before right), UAV 0 at the front row's
    /// centre. With `graph = "nearest"` the designed edges are the 8 grid neighbours (sides
    /// and diagonals, ≤ 1.01·√2·`edge_m`): a square grid of sides alone is not rigid under the
    /// range terms of Eq 4.10 (each square can shear). Any N works.
    Grid,
}

impl Shape {
    /// The only N this shape admits, if it fixes one.
    pub fn fixed_n(self) -> Option<usize> {
        match self {
            Shape::Triangle => Some(3),
            Shape::Square => Some(4),
            Shape::Line | Shape::Polygon | Shape::Lattice | Shape::Hexagon | Shape::Grid => None,
        }
    }
}

/// Which designed sensing/control graph (G_S = G_F) the shape uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphKind {
    /// Every pair is an edge.
    Complete,
    /// Each UAV senses its two polygon neighbours (a path for `line`).
    Ring,
    /// Pairs whose desired distance is at most 1.01 × `edge_m` (lattice neighbours; the ring
    /// for a polygon, the path for a line); 1.01·√2 × `edge_m` for the `grid` (sides and
    /// diagonals).
    Nearest,
    /// The edges listed in `formation.edges`.
    Custom,
}

/// How the desired headings ψ_fi,d are chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeadingRule {
    /// Every UAV faces the formation's x axis.
    Forward,
    /// Every UAV faces the bisector of its designed neighbours' desired bearings, centring a
    /// limited-FOV sensor on them (§7.2.1: "headings centring the camera").
    CentreNeighbours,
}

/// How the UAVs are placed on the ground at t = 0.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StartKind {
    /// At the desired positions (from the formation frame at the origin).
    Formation,
    /// Desired positions plus a uniform random offset of up to `start_spread_m` per axis and a
    /// random heading offset of up to `start_yaw_spread_deg` (from the world stream).
    Random,
}

/// Desired geometry (MODEL §7) and start placement.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FormationConfig {
    /// Number of UAVs.
    /// Domain: 1..=4096 (the shape's own size for `triangle`, `square`).
    pub n_uav: usize,
    /// Shape of the desired geometry.
    pub shape: Shape,
    /// Side length / neighbour distance \[m\].
    /// Domain: (0.2, 100).
    pub edge_m: f64,
    /// Formation height \[m\] (MODEL §9: 1 m).
    /// Domain: (0.2, 50).
    pub height_m: f64,
    /// Designed graph.
    pub graph: GraphKind,
    /// Edges (0-based pairs) for `graph = "custom"`.
    /// Domain: pairs of distinct indices below `n_uav`, non-empty for `graph = "custom"`.
    pub edges: Vec<[usize; 2]>,
    /// Desired headings.
    pub heading: HeadingRule,
    /// Index of the leader (leader-follower steering).
    /// Domain: an index below `n_uav`.
    pub leader: usize,
    /// Start placement.
    pub start: StartKind,
    /// Horizontal spread of random starts \[m\]. Domain: [0, 1000].
    pub start_spread_m: f64,
    /// Heading spread of random starts \[deg\]. Domain: [0, 180].
    pub start_yaw_spread_deg: f64,
}

impl Default for FormationConfig {
    fn default() -> Self {
        Self {
            n_uav: 4,
            shape: Shape::Polygon,
            edge_m: 1.5,
            height_m: 1.0,
            graph: GraphKind::Complete,
            edges: Vec::new(),
            heading: HeadingRule::Forward,
            leader: 0,
            start: StartKind::Random,
            start_spread_m: 0.3,
            start_yaw_spread_deg: 20.0,
        }
    }
}

/// Largest formation the engine accepts \[chosen\]. Per-UAV state is sparse (tracks per designed
/// neighbour, pairwise work through the spatial index), so memory and work grow with N and the
/// neighbourhood, not N²; 4096 keeps the ids well inside the index's `u32` and the sizes inside
/// what has been run (1000 UAVs measured, docs/PERFORMANCE.md).
pub const MAX_UAV: usize = 4096;

impl FormationConfig {
    /// Semantic checks of the section, keys relative to it (`n_uav`; the root places them
    /// under `formation`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if self.n_uav < 1 || self.n_uav > MAX_UAV {
            bad(
                "n_uav",
                &format!("an integer in 1..={MAX_UAV}"),
                self.n_uav.to_string(),
            );
        } else if let Some(n) = self.shape.fixed_n()
            && n != self.n_uav
        {
            let shape = format!("{:?}", self.shape).to_lowercase();
            bad(
                "n_uav",
                &format!(
                    "{n}, the only size of formation.shape = \"{shape}\" (use \"polygon\" for other sizes)"
                ),
                self.n_uav.to_string(),
            );
        }
        for e in &self.edges {
            if e[0] >= self.n_uav || e[1] >= self.n_uav || e[0] == e[1] {
                bad(
                    "edges",
                    "pairs of distinct UAV indices below formation.n_uav",
                    format!("{e:?}"),
                );
            }
        }
        if self.graph == GraphKind::Custom && self.edges.is_empty() {
            bad(
                "edges",
                "a non-empty list of pairs when formation.graph = \"custom\"",
                "[]".into(),
            );
        }
        if self.leader >= self.n_uav.max(1) {
            bad(
                "leader",
                "an index below formation.n_uav",
                self.leader.to_string(),
            );
        }
        if !(self.edge_m.is_finite() && self.edge_m > 0.2 && self.edge_m < 100.0) {
            bad(
                "edge_m",
                "a distance in metres, 0.2 < edge < 100",
                self.edge_m.to_string(),
            );
        }
        if !(self.height_m.is_finite() && self.height_m > 0.2 && self.height_m < 50.0) {
            bad(
                "height_m",
                "a height in metres, 0.2 < h < 50",
                self.height_m.to_string(),
            );
        }
        if !(0.0..=1.0e3).contains(&self.start_spread_m) {
            bad(
                "start_spread_m",
                "a distance in 0..=1000 m",
                self.start_spread_m.to_string(),
            );
        }
        if !(0.0..=180.0).contains(&self.start_yaw_spread_deg) {
            bad(
                "start_yaw_spread_deg",
                "an angle in 0..=180 degrees",
                self.start_yaw_spread_deg.to_string(),
            );
        }
        out
    }
}

/// Desired geometry in the formation frame F and the designed graph (G_S = G_F here).
#[derive(Clone, Debug, PartialEq)]
pub struct FormationSpec {
    /// Desired horizontal positions in F, centred on the geometric centre \[m\].
    pub pos_f: Vec<Vector2<f64>>,
    /// Desired headings ψ_fi,d in F \[rad\].
    pub yaw_f: Vec<f64>,
    /// Designed neighbours of each UAV (bidirectional, sorted).
    pub neighbours: Vec<Vec<usize>>,
    /// The leader (leader-follower steering).
    pub leader: usize,
    /// Formation height \[m\]; relative heights are zero (MODEL §9).
    pub height_m: f64,
}

impl FormationSpec {
    /// Builds the named shape of `cfg`. Headings are all zero in F (the formation x axis), so the
    /// desired bearings follow from the positions alone.
    pub fn from_config(cfg: &FormationConfig) -> Self {
        let n = cfg.n_uav;
        let a = cfg.edge_m;
        let pos: Vec<Vector2<f64>> = match cfg.shape {
            // A line across the formation's x axis (UAVs side by side, facing +x).
            Shape::Line => (0..n).map(|k| Vector2::new(0.0, -(k as f64) * a)).collect(),
            Shape::Polygon if n == 1 => vec![Vector2::zeros()],
            Shape::Lattice => lattice_arrowhead(n, a),
            Shape::Hexagon => hexagon_patch(n, a),
            Shape::Grid => square_grid(n, a),
            Shape::Triangle | Shape::Square | Shape::Polygon => {
                // Regular N-gon of side a: circumradius a / (2 sin(π/N)). Vertex 0 at the front,
                // numbered counter-clockwise; for N = 2 this is a pair across the x axis.
                let r = a / (2.0 * (PI / n as f64).sin());
                (0..n)
                    .map(|k| {
                        let ang = 2.0 * PI * k as f64 / n as f64;
                        Vector2::new(r * ang.cos(), r * ang.sin())
                    })
                    .collect()
            }
        };
        let c = pos.iter().fold(Vector2::zeros(), |s, p| s + p) / n as f64;
        let pos_f: Vec<Vector2<f64>> = pos.iter().map(|p| p - c).collect();
        let neighbours: Vec<Vec<usize>> = match cfg.graph {
            GraphKind::Custom => {
                let mut nb = vec![Vec::new(); n];
                for e in &cfg.edges {
                    nb[e[0]].push(e[1]);
                    nb[e[1]].push(e[0]);
                }
                for v in &mut nb {
                    v.sort_unstable();
                    v.dedup();
                }
                nb
            }
            GraphKind::Nearest => {
                let reach = if cfg.shape == Shape::Grid {
                    1.01 * 2f64.sqrt() * a
                } else {
                    1.01 * a
                };
                nearest_graph(&pos_f, reach)
            }
            GraphKind::Complete => (0..n)
                .map(|i| (0..n).filter(|&j| j != i).collect())
                .collect(),
            GraphKind::Ring => (0..n)
                .map(|i| {
                    let mut v = Vec::new();
                    let closed = cfg.shape != Shape::Line && n > 2;
                    if i > 0 {
                        v.push(i - 1);
                    } else if closed {
                        v.push(n - 1);
                    }
                    if i + 1 < n {
                        v.push(i + 1);
                    } else if closed {
                        v.push(0);
                    }
                    v.sort_unstable();
                    v.dedup();
                    v
                })
                .collect(),
        };
        let yaw_f = match cfg.heading {
            HeadingRule::Forward => vec![0.0; n],
            HeadingRule::CentreNeighbours => (0..n)
                .map(|i| {
                    // Direction of the sum of unit vectors to the designed neighbours (the
                    // bisector for two); forward when there are none or they cancel.
                    let s = neighbours[i]
                        .iter()
                        .fold(Vector2::zeros(), |a: Vector2<f64>, &j| {
                            a + (pos_f[j] - pos_f[i]).normalize()
                        });
                    if s.norm() > 1e-9 { s.y.atan2(s.x) } else { 0.0 }
                })
                .collect(),
        };
        Self {
            pos_f,
            yaw_f,
            neighbours,
            leader: cfg.leader,
            height_m: cfg.height_m,
        }
    }

    /// Number of UAVs.
    pub fn n(&self) -> usize {
        self.pos_f.len()
    }

    /// Desired horizontal position of j relative to i, in i's desired flying frame
    /// (rotated by −ψ_fi,d).
    pub fn desired_rel_l(&self, i: usize, j: usize) -> Vector2<f64> {
        let d = self.pos_f[j] - self.pos_f[i];
        let (s, c) = self.yaw_f[i].sin_cos();
        Vector2::new(c * d.x + s * d.y, -s * d.x + c * d.y)
    }

    /// Desired horizontal range e_ij,d \[m\].
    pub fn desired_range(&self, i: usize, j: usize) -> f64 {
        (self.pos_f[j] - self.pos_f[i]).norm()
    }

    /// Desired bearing β_ij,d in i's flying frame \[rad\].
    pub fn desired_bearing(&self, i: usize, j: usize) -> f64 {
        let d = self.desired_rel_l(i, j);
        d.y.atan2(d.x)
    }

    /// Desired ψ_ij,d = ψ_fj,d − ψ_fi,d \[rad\].
    pub fn desired_rel_yaw(&self, i: usize, j: usize) -> f64 {
        wrap_pi(self.yaw_f[j] - self.yaw_f[i])
    }

    /// Whether j is a designed neighbour of i.
    pub fn is_neighbour(&self, i: usize, j: usize) -> bool {
        self.neighbours[i].binary_search(&j).is_ok()
    }

    /// Designed edges (i < j).
    pub fn edges(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.neighbours
            .iter()
            .enumerate()
            .flat_map(|(i, nb)| nb.iter().filter(move |&&j| j > i).map(move |&j| (i, j)))
    }
}

/// Places of the lattice arrowhead (see [`Shape::Lattice`]): row r (0-based) sits
/// r·a·√3/2 behind the front; its r + 1 lattice places are at y = (k − r/2)·a, taken centre-out,
/// left (+y) before right.
fn lattice_arrowhead(n: usize, a: f64) -> Vec<Vector2<f64>> {
    let mut out = Vec::with_capacity(n);
    let mut r = 0usize;
    while out.len() < n {
        let mut places: Vec<f64> = (0..=r).map(|k| (k as f64 - 0.5 * r as f64) * a).collect();
        // Centre-out order: by |y|, then left (+y) first; exact ties broken by sign.
        places.sort_by(|p, q| p.abs().total_cmp(&q.abs()).then(q.total_cmp(p)));
        for y in places {
            if out.len() == n {
                break;
            }
            out.push(Vector2::new(-(r as f64) * a * 3f64.sqrt() / 2.0, y));
        }
        r += 1;
    }
    out
}

/// The pairs of `pos` at most `reach` apart, per UAV ascending: one pass over a sort by x, so
/// building a 1000-UAV formation's graph is not N² (construction only, not per step).
fn nearest_graph(pos: &[Vector2<f64>], reach: f64) -> Vec<Vec<usize>> {
    let n = pos.len();
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by(|&p, &q| pos[p].x.total_cmp(&pos[q].x).then(p.cmp(&q)));
    let mut nb = vec![Vec::new(); n];
    for (k, &i) in order.iter().enumerate() {
        for &j in &order[k + 1..] {
            if pos[j].x - pos[i].x > reach {
                break;
            }
            if (pos[j] - pos[i]).norm() <= reach {
                nb[i].push(j);
                nb[j].push(i);
            }
        }
    }
    for v in &mut nb {
        v.sort_unstable();
    }
    nb
}

/// Orders places front to back: by x descending, then |y|, then left (+y) first — so UAV 0 is
/// the front (the leader's place, `formation.leader = 0`) and ids grow towards the back.
fn front_to_back(mut places: Vec<Vector2<f64>>) -> Vec<Vector2<f64>> {
    let key = |v: f64| (v * 1e6).round();
    places.sort_by(|p, q| {
        key(q.x)
            .total_cmp(&key(p.x))
            .then(key(p.y.abs()).total_cmp(&key(q.y.abs())))
            .then(q.y.total_cmp(&p.y))
    });
    places
}

/// Places of the hexagonal patch (see [`Shape::Hexagon`]): the N places of the triangular
/// lattice nearest the centre, ties (one ring) by angle from the front (+x), counter-clockwise
/// first; then ordered front to back.
fn hexagon_patch(n: usize, a: f64) -> Vec<Vector2<f64>> {
    // Rings 0..=k hold 1 + 3k(k+1) places; k rings more than enough for N.
    let mut k = 0i64;
    while ((1 + 3 * k * (k + 1)) as usize) < n {
        k += 1;
    }
    let k = k + 1;
    let (e1, e2) = (
        Vector2::new(a, 0.0),
        Vector2::new(0.5 * a, 0.5 * 3f64.sqrt() * a),
    );
    let mut all: Vec<(i64, f64, Vector2<f64>)> = Vec::new();
    for u in -k..=k {
        for v in -k..=k {
            // Hexagonal ring index of lattice point u·e1 + v·e2.
            let ring = u.abs().max(v.abs()).max((u + v).abs());
            if ring <= k {
                let p = e1 * u as f64 + e2 * v as f64;
                let ang = p.y.atan2(p.x).rem_euclid(2.0 * PI);
                all.push((ring, ang, p));
            }
        }
    }
    all.sort_by(|p, q| p.0.cmp(&q.0).then(p.1.total_cmp(&q.1)));
    front_to_back(all.into_iter().take(n).map(|x| x.2).collect())
}

/// Places of the square grid (see [`Shape::Grid`]): ⌈√N⌉ columns, row r at x = −r·a, each row
/// taken centre-out, left before right.
fn square_grid(n: usize, a: f64) -> Vec<Vector2<f64>> {
    let cols = ((n as f64).sqrt().ceil() as usize).max(1);
    let mut out = Vec::with_capacity(n);
    let mut r = 0usize;
    while out.len() < n {
        let mut row: Vec<f64> = (0..cols)
            .map(|c| (c as f64 - 0.5 * (cols - 1) as f64) * a)
            .collect();
        row.sort_by(|p, q| p.abs().total_cmp(&q.abs()).then(q.total_cmp(p)));
        for y in row {
            if out.len() == n {
                break;
            }
            out.push(Vector2::new(-(r as f64) * a, y));
        }
        r += 1;
    }
    out
}

/// Hop groups of the lattice arrowhead: the row of each UAV (0 = the front L1), which equals its
/// hop distance from the front in the nearest-neighbour graph.
pub fn lattice_rows(n: usize) -> Vec<usize> {
    let mut rows = Vec::with_capacity(n);
    let mut r = 0;
    while rows.len() < n {
        for _ in 0..=r {
            if rows.len() < n {
                rows.push(r);
            }
        }
        r += 1;
    }
    rows
}

/// The formation-control gains of Eqs 4.9–4.13 and their saturations (from [`ControlConfig`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FormationGains {
    /// k_p [1/s²].
    pub kp: f64,
    /// k_v [1/s].
    pub kv: f64,
    /// k_ψ [1/s].
    pub kpsi: f64,
    /// k_p1 [1/s²].
    pub kp1: f64,
    /// k_v1 [1/s].
    pub kv1: f64,
    /// Horizontal acceleration saturation [m/s²].
    pub a_max: f64,
    /// Vertical acceleration saturation [m/s²].
    pub az_max: f64,
    /// Yaw-rate saturation [rad/s].
    pub yaw_rate_max: f64,
}

impl FormationGains {
    /// Gains from the scenario's control section.
    pub fn from_config(c: &ControlConfig) -> Self {
        Self {
            kp: c.kp,
            kv: c.kv,
            kpsi: c.kpsi,
            kp1: c.kp1,
            kv1: c.kv1,
            a_max: c.a_max_mps2,
            az_max: 0.5 * c.a_max_mps2,
            yaw_rate_max: c.yaw_rate_max_dps.to_radians(),
        }
    }
}

/// What UAV i knows about one tracked neighbour, in its flying frame L_i.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourEstimate {
    /// Neighbour id.
    pub id: usize,
    /// x_ij in L_i \[m\].
    pub rel_pos_l: Vector3<f64>,
    /// v_ij = v_j − v_i in L_i [m/s].
    pub rel_vel_l: Vector3<f64>,
    /// ψ_ij \[rad\].
    pub rel_yaw: f64,
    /// Laplacian weight L_ij (filled by the caller: 1/N_i for the baseline).
    pub weight: f64,
}

/// UAV i's own estimates (self-state KF, §4.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnEstimate {
    /// Height z_i \[m\].
    pub z_m: f64,
    /// Velocity v_i in L_i [m/s].
    pub vel_l: Vector3<f64>,
}

/// What UAV i's own height and velocity track (Eqs 4.12–4.13): the steering layer's reference
/// z_d and v_d, the counterpart of [`OwnEstimate`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OwnReference {
    /// Desired height z_d \[m\].
    pub z_m: f64,
    /// Desired velocity v_d in L_i [m/s] (horizontal v_h,d and vertical).
    pub vel_l: Vector3<f64>,
}

/// Output of the formation layer: desired acceleration in L_i and desired yaw rate.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FormationCommand {
    /// Desired acceleration in L_i [m/s²] (Eqs 4.12–4.13, saturated).
    pub accel_l: Vector3<f64>,
    /// Desired yaw rate ω_z,d [rad/s] (Eq 4.11, saturated).
    pub yaw_rate: f64,
}

/// Eqs 4.9–4.13 for UAV `i`: the consensus terms over the tracked designed neighbours `nbrs`
/// (weights already set), plus own velocity/height tracking from `own` towards `reference`.
/// `yaw_weight(j)` is c_ij of Eq 4.11 (1 for every neighbour in the baseline).
pub fn baseline_law(
    g: &FormationGains,
    spec: &FormationSpec,
    i: usize,
    own: &OwnEstimate,
    nbrs: &[NeighbourEstimate],
    reference: &OwnReference,
) -> FormationCommand {
    let mut a_h = Vector2::zeros();
    let mut a_z = 0.0;
    let mut w = 0.0;
    for nb in nbrs {
        let j = nb.id;
        let x = nb.rel_pos_l;
        let e = x.xy().norm();
        let lij = nb.weight;
        // 4.9: relative heights are designed to be zero (flat formations, MODEL §9).
        a_z += g.kp * lij * x.z + g.kv * lij * nb.rel_vel_l.z;
        // 4.10: the range term acts along the unit bearing r_ij; guard the degenerate e → 0.
        if e > 1e-6 {
            let r = x.xy() / e;
            a_h += r * (g.kp * lij * (e - spec.desired_range(i, j)));
        }
        a_h += nb.rel_vel_l.xy() * (g.kv * lij);
        // 4.11 with c_ij = 1; the bearing error is wrapped so a neighbour seen just behind does
        // not spin the UAV the long way round.
        let beta = x.y.atan2(x.x);
        w += g.kpsi * lij * wrap_pi(beta - spec.desired_bearing(i, j));
    }
    // 4.12 / 4.13: own height and horizontal velocity tracking.
    let (z_d, v_d_l) = (reference.z_m, &reference.vel_l);
    a_z += g.kp1 * (z_d - own.z_m) + g.kv1 * (v_d_l.z - own.vel_l.z);
    a_h += (v_d_l.xy() - own.vel_l.xy()) * g.kv1;
    let n = a_h.norm();
    if n > g.a_max {
        a_h *= g.a_max / n;
    }
    FormationCommand {
        accel_l: Vector3::new(a_h.x, a_h.y, a_z.clamp(-g.az_max, g.az_max)),
        yaw_rate: w.clamp(-g.yaw_rate_max, g.yaw_rate_max),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square() -> FormationSpec {
        FormationSpec::from_config(&FormationConfig {
            n_uav: 4,
            ..Default::default()
        })
    }

    fn gains() -> FormationGains {
        FormationGains::from_config(&ControlConfig::default())
    }

    /// Relative estimates of every neighbour of i at the desired geometry, shifted by `dj` for
    /// neighbour `pert` (positions in L_i with i at its desired heading).
    fn at_desired(
        spec: &FormationSpec,
        i: usize,
        pert: usize,
        dj: Vector3<f64>,
    ) -> Vec<NeighbourEstimate> {
        let nb = &spec.neighbours[i];
        nb.iter()
            .map(|&j| {
                let d = spec.desired_rel_l(i, j);
                let mut x = Vector3::new(d.x, d.y, 0.0);
                if j == pert {
                    x += dj;
                }
                NeighbourEstimate {
                    id: j,
                    rel_pos_l: x,
                    rel_vel_l: Vector3::zeros(),
                    rel_yaw: 0.0,
                    weight: 1.0 / nb.len() as f64,
                }
            })
            .collect()
    }

    fn hover() -> OwnEstimate {
        OwnEstimate {
            z_m: 1.0,
            vel_l: Vector3::zeros(),
        }
    }

    /// The reference of a hover at 1 m.
    fn hold() -> OwnReference {
        OwnReference {
            z_m: 1.0,
            vel_l: Vector3::zeros(),
        }
    }

    #[test]
    fn square_geometry() {
        let s = square();
        assert!((s.desired_range(0, 1) - 1.5).abs() < 1e-12);
        assert!((s.desired_range(0, 2) - 1.5 * 2f64.sqrt()).abs() < 1e-12);
        let c = s.pos_f.iter().fold(Vector2::zeros(), |a, p| a + p);
        assert!(c.norm() < 1e-12);
        assert_eq!(s.edges().count(), 6);
    }

    #[test]
    fn at_desired_geometry_the_command_is_zero() {
        let s = square();
        for i in 0..4 {
            let cmd = baseline_law(
                &gains(),
                &s,
                i,
                &hover(),
                &at_desired(&s, i, usize::MAX, Vector3::zeros()),
                &hold(),
            );
            assert!(
                cmd.accel_l.norm() < 1e-9 && cmd.yaw_rate.abs() < 1e-9,
                "{cmd:?}"
            );
        }
    }

    #[test]
    fn sign_range_term_closes_a_too_far_neighbour() {
        // Neighbour 1 moved 0.3 m further away along its bearing: i must accelerate towards it.
        let s = square();
        let d = s.desired_rel_l(0, 1);
        let u = Vector3::new(d.x, d.y, 0.0).normalize();
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &hover(),
            &at_desired(&s, 0, 1, u * 0.3),
            &hold(),
        );
        assert!(cmd.accel_l.dot(&u) > 0.0, "{cmd:?}");
        // ... and away from a too-close one.
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &hover(),
            &at_desired(&s, 0, 1, -u * 0.3),
            &hold(),
        );
        assert!(cmd.accel_l.dot(&u) < 0.0, "{cmd:?}");
    }

    #[test]
    fn sign_height_term_follows_a_higher_neighbour() {
        let s = square();
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &hover(),
            &at_desired(&s, 0, 2, Vector3::new(0.0, 0.0, 0.3)),
            &hold(),
        );
        assert!(cmd.accel_l.z > 0.0);
        // Own height below z_d pulls up (4.12).
        let low = OwnEstimate {
            z_m: 0.8,
            vel_l: Vector3::zeros(),
        };
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &low,
            &at_desired(&s, 0, usize::MAX, Vector3::zeros()),
            &hold(),
        );
        assert!(cmd.accel_l.z > 0.0);
    }

    #[test]
    fn sign_yaw_term_turns_towards_a_neighbour_further_left() {
        // Rotate neighbour 1 by +10° about i (further left than desired): i must turn left (ω > 0),
        // which reduces β_ij (dβ/dt = −ψ̇ for a static neighbour).
        let s = square();
        let d = s.desired_rel_l(0, 1);
        let (sn, cs) = 10f64.to_radians().sin_cos();
        let rotated = Vector3::new(cs * d.x - sn * d.y, sn * d.x + cs * d.y, 0.0);
        let shift = rotated - Vector3::new(d.x, d.y, 0.0);
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &hover(),
            &at_desired(&s, 0, 1, shift),
            &hold(),
        );
        assert!(cmd.yaw_rate > 0.0, "{cmd:?}");
    }

    #[test]
    fn sign_velocity_terms() {
        // A neighbour moving away at +x relative velocity drags i along (k_v term) and own
        // velocity error is damped (k_v1 term): a desired +x velocity accelerates +x.
        let s = square();
        let mut nb = at_desired(&s, 0, usize::MAX, Vector3::zeros());
        nb[0].rel_vel_l = Vector3::new(0.5, 0.0, 0.0);
        let cmd = baseline_law(&gains(), &s, 0, &hover(), &nb, &hold());
        assert!(cmd.accel_l.x > 0.0);
        let cmd = baseline_law(
            &gains(),
            &s,
            0,
            &hover(),
            &at_desired(&s, 0, usize::MAX, Vector3::zeros()),
            &OwnReference {
                vel_l: Vector3::new(0.5, 0.0, 0.0),
                ..hold()
            },
        );
        assert!(cmd.accel_l.x > 0.0 && cmd.accel_l.y.abs() < 1e-12);
    }

    #[test]
    fn lattice_formations_are_rigid_not_complete_and_rows_are_hop_groups() {
        for n in 2..=10 {
            let cfg = FormationConfig {
                n_uav: n,
                shape: Shape::Lattice,
                graph: GraphKind::Nearest,
                edge_m: 1.7,
                ..Default::default()
            };
            let s = FormationSpec::from_config(&cfg);
            let e = s.edges().count();
            // Triangulated: 2N − 3 edges (Laman count, minimally rigid) for N ≥ 2 in these shapes,
            // complete only up to 3.
            assert!(e >= 2 * n - 3, "N = {n}: {e} edges");
            if n > 3 {
                assert!(e < n * (n - 1) / 2, "N = {n} must not be complete");
            }
            for (i, j) in s.edges() {
                assert!((s.desired_range(i, j) - 1.7).abs() < 1e-9);
            }
            // Non-designed pairs are the lattice's second neighbours or further (≥ 2.94 m).
            for i in 0..n {
                for j in 0..n {
                    if i != j && !s.is_neighbour(i, j) {
                        assert!(s.desired_range(i, j) > 2.9);
                    }
                }
            }
            // Rows = hop distance from the front (BFS over the designed graph).
            let rows = lattice_rows(n);
            let mut hop = vec![usize::MAX; n];
            hop[0] = 0;
            let mut q = std::collections::VecDeque::from([0usize]);
            while let Some(u) = q.pop_front() {
                for &v in &s.neighbours[u] {
                    if hop[v] == usize::MAX {
                        hop[v] = hop[u] + 1;
                        q.push_back(v);
                    }
                }
            }
            assert_eq!(hop, rows, "N = {n}");
            // The front is the UAV furthest along the formation's x axis.
            assert!((1..n).all(|k| s.pos_f[k].x < s.pos_f[0].x));
        }
    }

    /// Hop groups by breadth-first search from UAV 0 over the designed graph.
    fn bfs(s: &FormationSpec) -> Vec<usize> {
        let n = s.n();
        let mut hop = vec![usize::MAX; n];
        hop[0] = 0;
        let mut q = std::collections::VecDeque::from([0usize]);
        while let Some(u) = q.pop_front() {
            for &v in &s.neighbours[u] {
                if hop[v] == usize::MAX {
                    hop[v] = hop[u] + 1;
                    q.push_back(v);
                }
            }
        }
        hop
    }

    #[test]
    fn hexagon_and_grid_patches_are_rigid_local_and_led_from_the_front() {
        for shape in [Shape::Hexagon, Shape::Grid] {
            for n in [2usize, 3, 7, 10, 19, 25, 50, 100, 1000] {
                let s = FormationSpec::from_config(&FormationConfig {
                    n_uav: n,
                    shape,
                    graph: GraphKind::Nearest,
                    edge_m: 1.7,
                    ..Default::default()
                });
                let e = s.edges().count();
                assert!(e >= 2 * n - 3, "{shape:?} N = {n}: {e} edges, not rigid");
                let (max_deg, reach) = match shape {
                    Shape::Hexagon => (6, 1.7 + 1e-9),
                    _ => (8, 1.7 * 2f64.sqrt() + 1e-9),
                };
                assert!(s.neighbours.iter().all(|nb| nb.len() <= max_deg));
                for (i, j) in s.edges() {
                    assert!(s.desired_range(i, j) <= reach, "{shape:?} N = {n}: {i}–{j}");
                }
                // Every place distinct, and no two closer than the spacing.
                for i in 0..n.min(120) {
                    for j in 0..i {
                        assert!(s.desired_range(i, j) > 1.7 - 1e-9);
                    }
                }
                // UAV 0 (the default leader) is the front; hop groups reach everyone and grow
                // towards the back (a deep hierarchy: about √N groups for a patch).
                assert!((1..n).all(|k| s.pos_f[k].x <= s.pos_f[0].x + 1e-9));
                let hop = bfs(&s);
                assert!(hop.iter().all(|&h| h != usize::MAX), "{shape:?} N = {n}");
                let depth = *hop.iter().max().unwrap();
                if n >= 100 {
                    assert!(depth >= 8, "{shape:?} N = {n}: {depth} hops");
                }
                for (k, &h) in hop.iter().enumerate() {
                    // Each hop is at most one neighbour spacing (√2 for the grid) back.
                    assert!(s.pos_f[0].x - s.pos_f[k].x <= h as f64 * reach + 1e-9);
                }
            }
        }
        // A full hexagon of two rings is the 19-UAV patch with its centre 6-connected.
        let s = FormationSpec::from_config(&FormationConfig {
            n_uav: 19,
            shape: Shape::Hexagon,
            graph: GraphKind::Nearest,
            ..Default::default()
        });
        assert_eq!(s.edges().count(), 42);
        assert_eq!(s.neighbours.iter().filter(|nb| nb.len() == 6).count(), 7);
    }

    #[test]
    fn shapes_and_graphs() {
        let cfg = FormationConfig {
            n_uav: 6,
            graph: GraphKind::Ring,
            ..Default::default()
        };
        let s = FormationSpec::from_config(&cfg);
        assert_eq!(s.neighbours[0], vec![1, 5]);
        for (i, j) in s.edges() {
            assert!((s.desired_range(i, j) - 1.5).abs() < 1e-9);
        }
        let l = FormationSpec::from_config(&FormationConfig {
            n_uav: 3,
            shape: Shape::Line,
            graph: GraphKind::Ring,
            ..Default::default()
        });
        assert_eq!(l.neighbours, vec![vec![1], vec![0, 2], vec![1]]);
        let t = FormationSpec::from_config(&FormationConfig {
            n_uav: 3,
            shape: Shape::Triangle,
            ..Default::default()
        });
        assert!((t.desired_range(1, 2) - 1.5).abs() < 1e-9);
    }
}
