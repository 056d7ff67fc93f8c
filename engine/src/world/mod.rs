//! The arena (§7.2.4 Scenario 2, MODEL §9 item 4): static obstacles declared in the scenario
//! (vertical cylinders, boxes, walls), line-of-sight tests for the relative sensors, solid contact
//! for the UAVs, and named course segments (regions of the floor plan) for the `segments` table.
//!
//! Obstacles stand on the floor and are `height_m` tall. Walls are solid, as Webots' rigid bodies
//! were [chosen, MODEL §9]: a UAV whose body sphere touches one is pushed back onto the surface
//! and keeps only its tangential velocity, so it slides along; contacts are counted, each with
//! its impact speed (the velocity component into the surface just before the push).
//!
//! What a contact does to the UAV is `course.contact` ([`ContactModel`]): it slides on
//! (`slide`), or a contact faster than `course.crash_speed_mps` crashes it (`crash`: motors off,
//! it falls and stays where it lands; `sim` carries it out). `course.uav_contact` makes two UAVs'
//! body spheres solid against each other too (`solid`) instead of passing through (`pass`).
//!
//! The `[course]` section ([`CourseConfig`]) is defined here with the obstacles it lists.

pub mod scenario2;

use crate::issue::ConfigIssue;
use nalgebra::{Vector2, Vector3};
pub use scenario2::Scenario2Course;
use serde::{Deserialize, Serialize};

/// One obstacle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Obstacle {
    /// A vertical cylinder (a pole, a tree trunk).
    Cylinder {
        /// Centre of the base \[m\].
        center: [f64; 2],
        /// Radius \[m\].
        radius_m: f64,
        /// Height \[m\].
        #[serde(default = "default_height")]
        height_m: f64,
    },
    /// A box, rotated by `yaw_deg` about its centre.
    Box {
        /// Centre of the base \[m\].
        center: [f64; 2],
        /// Side lengths along its own x and y \[m\].
        size_m: [f64; 2],
        /// Rotation \[deg\].
        #[serde(default)]
        yaw_deg: f64,
        /// Height \[m\].
        #[serde(default = "default_height")]
        height_m: f64,
    },
    /// A straight wall between two floor points.
    Wall {
        /// One end \[m\].
        from: [f64; 2],
        /// Other end \[m\].
        to: [f64; 2],
        /// Thickness \[m\].
        #[serde(default = "default_thickness")]
        thickness_m: f64,
        /// Height \[m\].
        #[serde(default = "default_height")]
        height_m: f64,
    },
}

fn default_height() -> f64 {
    3.0
}
fn default_thickness() -> f64 {
    0.1
}

/// A named region of the course (a convex or concave polygon on the floor).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SegmentRegion {
    /// Name (`bottleneck`, `curve1`, …): the `segment` column.
    pub name: String,
    /// Polygon vertices \[m\].
    pub polygon: Vec<[f64; 2]>,
}

/// Clutter: `count` vertical cylinders placed uniformly at random in `region`, at least
/// `min_gap_m` apart (surface to surface), drawn from the run's clutter stream so that every
/// seed sees its own field and cells that differ only in a swept parameter see the same one.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ClutterConfig {
    /// [x_min, y_min, x_max, y_max] \[m\].
    pub region: [f64; 4],
    /// Number of cylinders.
    pub count: usize,
    /// Radius \[m\].
    pub radius_m: f64,
    /// Height \[m\].
    pub height_m: f64,
    /// Minimum gap between cylinders \[m\].
    pub min_gap_m: f64,
}

/// What a contact does to the UAV (`course.contact`, §7.2.4 Scenario 2; docs/MODEL.md §9).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ContactModel {
    /// Pushed back onto the surface, the normal velocity removed: it slides along and flies on,
    /// whatever the impact speed (the behaviour before crashes existed).
    #[default]
    Slide,
    /// As `slide`, but an impact faster than `course.crash_speed_mps` (into an obstacle or
    /// another UAV) crashes it: motors off, it falls, stays where it lands, and is no longer
    /// sensed (see `sim`).
    Crash,
}

/// Whether two UAVs' body spheres are solid against each other (`course.uav_contact`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum UavContact {
    /// They pass through each other; only the metrics count the approach (the behaviour before
    /// solid UAVs existed, kept as the default so scenarios that do not ask stay bit-identical).
    #[default]
    Pass,
    /// Solid like the obstacles: two body spheres that touch are pushed apart along the line of
    /// their centres and their approaching relative velocity is removed (a perfectly inelastic
    /// contact of equal masses); the impact speed is that relative speed.
    Solid,
}

/// Impact speed above which a UAV crashes under `course.contact = "crash"` \[m/s\]
/// [chosen: 1.0 m/s, a Hummingbird-class rotor's survival speed, argued in docs/MODEL.md §9
/// "Contacts": a 2-blade 8\" rotor at hover (≈ 432 rad/s, 69 rev/s) passes a blade over the
/// contact point every 7.3 ms, so at 1 m/s the disc cuts about 7 mm into the obstacle between
/// blade passes — about what a flexible 8\" blade's tip bends away; faster, each pass is a
/// full blade strike that breaks or stops the blade. Never fitted to an M2.]
pub const DEFAULT_CRASH_SPEED_MPS: f64 = 1.0;

/// The arena: a label, static obstacles, and named course segments (MODEL §9 item 4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CourseConfig {
    /// The course's name (`empty`, `cluttered`, `scenario2`, …): the `course` column.
    /// `scenario2` generates the §7.2.4 Scenario 2 course from `[course.scenario2]`.
    pub kind: String,
    /// Obstacles (`[[course.obstacles]]` with `kind = "cylinder" | "box" | "wall"`).
    pub obstacles: Vec<Obstacle>,
    /// Named segments (`[[course.segments]]`, a floor polygon each) for the `segments` table.
    pub segments: Vec<SegmentRegion>,
    /// Randomly placed clutter (cylinders drawn from the run's seed), added to `obstacles`.
    pub clutter: Option<ClutterConfig>,
    /// The parametric Scenario 2 course (with `kind = "scenario2"`): its obstacles, clutter and
    /// segments are generated, in addition to any `obstacles` listed.
    pub scenario2: Option<Scenario2Course>,
    /// Radius of the UAV's body sphere for contacts with obstacles \[m\] [chosen: 0.25 m, the arm
    /// of 0.17 m plus a propeller radius of ≈ 0.1 m, less a little for the rotor-disc gaps].
    pub body_radius_m: f64,
    /// What a contact does (`slide` | `crash`) [chosen default `slide`: the behaviour before
    /// crashes existed; the §7.2.4 scenarios set it].
    pub contact: ContactModel,
    /// With `contact = "crash"`: the impact speed (normal to an obstacle's surface, or the
    /// approach speed of two UAVs) above which a UAV crashes \[m/s\]
    /// ([`DEFAULT_CRASH_SPEED_MPS`], \[chosen\] from the rotor's survival speed).
    pub crash_speed_mps: f64,
    /// UAV–UAV contacts: `pass` (through each other) | `solid` (like obstacles) [chosen default
    /// `pass`, so every scenario that does not set it stays bit-identical; the §7.2.4 scenarios
    /// set `solid`, as Webots' rigid bodies were].
    pub uav_contact: UavContact,
}

impl Default for CourseConfig {
    fn default() -> Self {
        Self {
            kind: "empty".into(),
            obstacles: Vec::new(),
            segments: Vec::new(),
            clutter: None,
            scenario2: None,
            body_radius_m: 0.25,
            contact: ContactModel::Slide,
            crash_speed_mps: DEFAULT_CRASH_SPEED_MPS,
            uav_contact: UavContact::Pass,
        }
    }
}

impl CourseConfig {
    /// Semantic checks of the section, keys relative to it (`segments[0].polygon`; the root
    /// places them under `course`).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        for (k, seg) in self.segments.iter().enumerate() {
            if seg.polygon.len() < 3 {
                bad(
                    &format!("segments[{k}].polygon"),
                    "at least 3 vertices",
                    format!("{:?}", seg.polygon),
                );
            }
        }
        // The arena's extent \[chosen\]: a course of kilometres, not of 1e308 m.
        const MAX_XY_M: f64 = 1.0e5;
        let mut c = crate::issue::Checks::new();
        for (k, o) in self.obstacles.iter().enumerate() {
            let at = |f: &str| format!("obstacles[{k}].{f}");
            let height = match o {
                Obstacle::Cylinder {
                    center,
                    radius_m,
                    height_m,
                } => {
                    c.all_within(
                        &at("center"),
                        center,
                        -MAX_XY_M,
                        MAX_XY_M,
                        "coordinates in m",
                    );
                    c.positive(&at("radius_m"), *radius_m, 1.0e3, "a radius in m");
                    height_m
                }
                Obstacle::Box {
                    center,
                    size_m,
                    yaw_deg,
                    height_m,
                } => {
                    c.all_within(
                        &at("center"),
                        center,
                        -MAX_XY_M,
                        MAX_XY_M,
                        "coordinates in m",
                    );
                    c.all_positive(&at("size_m"), size_m, 1.0e4, "sizes in m");
                    c.within(
                        &at("yaw_deg"),
                        *yaw_deg,
                        -360.0,
                        360.0,
                        "an angle in degrees",
                    );
                    height_m
                }
                Obstacle::Wall {
                    from,
                    to,
                    thickness_m,
                    height_m,
                } => {
                    c.all_within(&at("from"), from, -MAX_XY_M, MAX_XY_M, "coordinates in m");
                    c.all_within(&at("to"), to, -MAX_XY_M, MAX_XY_M, "coordinates in m");
                    c.positive(&at("thickness_m"), *thickness_m, 1.0e3, "a thickness in m");
                    height_m
                }
            };
            c.positive(&at("height_m"), *height, 1.0e3, "a height in m");
        }
        for (k, seg) in self.segments.iter().enumerate() {
            let flat: Vec<f64> = seg.polygon.iter().flatten().copied().collect();
            c.all_within(
                &format!("segments[{k}].polygon"),
                &flat,
                -MAX_XY_M,
                MAX_XY_M,
                "vertex coordinates in m",
            );
        }
        if let Some(cl) = &self.clutter {
            c.all_within(
                "clutter.region",
                &cl.region,
                -MAX_XY_M,
                MAX_XY_M,
                "coordinates in m",
            );
            c.positive("clutter.height_m", cl.height_m, 1.0e3, "a height in m");
            c.within("clutter.min_gap_m", cl.min_gap_m, 0.0, 1.0e3, "a gap in m");
        }
        out.extend(c.finish());
        let mut bad = |k: &str, e: &str, f: String| out.push(ConfigIssue::new(k, e, f));
        if let Some(c) = &self.clutter {
            if !(c.region[2] > c.region[0] && c.region[3] > c.region[1]) {
                bad(
                    "clutter.region",
                    "[x_min, y_min, x_max, y_max] with max > min",
                    format!("{:?}", c.region),
                );
            }
            if !(c.radius_m > 0.0 && c.radius_m.is_finite()) || c.count > 10_000 {
                bad(
                    "clutter",
                    "radius_m > 0 and count ≤ 10000",
                    format!("radius {} count {}", c.radius_m, c.count),
                );
            }
        }
        if !(self.body_radius_m > 0.0 && self.body_radius_m <= 10.0) {
            bad(
                "body_radius_m",
                "a radius > 0 and ≤ 10 m",
                self.body_radius_m.to_string(),
            );
        }
        if !(self.crash_speed_mps.is_finite()
            && self.crash_speed_mps > 0.0
            && self.crash_speed_mps <= 50.0)
        {
            bad(
                "crash_speed_mps",
                "an impact speed in (0, 50] m/s",
                self.crash_speed_mps.to_string(),
            );
        }
        match (&self.scenario2, self.kind == "scenario2") {
            (Some(s2), true) => {
                out.extend(s2.issues().into_iter().map(|i| i.under("scenario2")));
                if !self.segments.is_empty() || self.clutter.is_some() {
                    out.push(ConfigIssue::new(
                        "segments",
                        "no [[course.segments]] or [course.clutter] with kind = \"scenario2\" \
                         (it generates them)",
                        "given",
                    ));
                }
            }
            (None, true) => out.push(
                ConfigIssue::new("scenario2", "a [course.scenario2] section", "none")
                    .with_help("kind = \"scenario2\" generates the course from it"),
            ),
            (Some(_), false) => out.push(
                ConfigIssue::new("kind", "\"scenario2\" with [course.scenario2]", &self.kind)
                    .with_help("remove [course.scenario2] or set course.kind = \"scenario2\""),
            ),
            (None, false) => {}
        }
        out
    }
}

impl CourseConfig {
    /// The course as flown: a `scenario2` course's generated obstacles, clutter and segments
    /// added to the listed ones; any other course as it is.
    pub fn resolved(&self) -> CourseConfig {
        let mut c = self.clone();
        if let Some(s2) = &self.scenario2 {
            c.obstacles.extend(s2.obstacles());
            c.segments = s2.segments();
            c.clutter = Some(s2.clutter());
        }
        c
    }

    /// The polygon of the segment called `name`, if the resolved course has one.
    pub fn segment_polygon(&self, name: &str) -> Option<Vec<[f64; 2]>> {
        self.resolved()
            .segments
            .into_iter()
            .find(|s| s.name == name)
            .map(|s| s.polygon)
    }
}

impl Default for ClutterConfig {
    fn default() -> Self {
        Self {
            region: [0.0, 0.0, 10.0, 5.0],
            count: 12,
            radius_m: 0.15,
            height_m: 3.0,
            min_gap_m: 1.0,
        }
    }
}

impl ClutterConfig {
    /// The cylinders. Rejection sampling with a bounded number of tries per cylinder, so a
    /// region too small for `count` simply yields fewer.
    pub fn place(&self, rng: &mut impl rand::Rng) -> Vec<Obstacle> {
        use rand::RngExt;
        let [x0, y0, x1, y1] = self.region;
        let mut out: Vec<Obstacle> = Vec::with_capacity(self.count);
        let mut centres: Vec<[f64; 2]> = Vec::with_capacity(self.count);
        let min_d = 2.0 * self.radius_m + self.min_gap_m;
        for _ in 0..self.count {
            for _try in 0..200 {
                let c = [rng.random_range(x0..x1), rng.random_range(y0..y1)];
                if centres
                    .iter()
                    .all(|o| ((o[0] - c[0]).powi(2) + (o[1] - c[1]).powi(2)).sqrt() >= min_d)
                {
                    centres.push(c);
                    out.push(Obstacle::Cylinder {
                        center: c,
                        radius_m: self.radius_m,
                        height_m: self.height_m,
                    });
                    break;
                }
            }
        }
        out
    }
}

/// An obstacle prepared for fast queries: every shape is a 2-D "capsule-like" primitive on the
/// floor extruded to a height.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Shape {
    /// Circle.
    Circle { c: Vector2<f64>, r: f64 },
    /// Oriented rectangle: centre, unit axes and half sizes.
    Rect {
        c: Vector2<f64>,
        ax: Vector2<f64>,
        ay: Vector2<f64>,
        hx: f64,
        hy: f64,
    },
}

/// An obstacle's footprint on the floor, for plots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Footprint {
    /// A circle.
    Circle {
        /// Centre \[m\].
        center: [f64; 2],
        /// Radius \[m\].
        radius: f64,
    },
    /// An oriented rectangle.
    Rect {
        /// Centre \[m\].
        center: [f64; 2],
        /// Half sizes along its axes \[m\].
        half: [f64; 2],
        /// Rotation \[rad\].
        angle: f64,
    },
}

/// Signed distance from the floor point `p` to the footprint of `s` (negative inside) and the
/// outward normal at the closest point.
fn surface(s: &Shape, p: &Vector2<f64>) -> (f64, Vector2<f64>) {
    match *s {
        Shape::Circle { c, r } => {
            let d = p - c;
            let l = d.norm();
            let n = if l > 1e-12 {
                d / l
            } else {
                Vector2::new(1.0, 0.0)
            };
            (l - r, n)
        }
        Shape::Rect { c, ax, ay, hx, hy } => {
            let d = p - c;
            let (u, v) = (d.dot(&ax), d.dot(&ay));
            let (qu, qv) = (u.clamp(-hx, hx), v.clamp(-hy, hy));
            if u.abs() <= hx && v.abs() <= hy {
                // Inside: leave through the nearest face.
                let (du, dv) = (hx - u.abs(), hy - v.abs());
                if du < dv {
                    (-du, ax * u.signum())
                } else {
                    (-dv, ay * v.signum())
                }
            } else {
                let e = d - (ax * qu + ay * qv);
                let l = e.norm();
                (l, e / l.max(1e-12))
            }
        }
    }
}

/// Floor-plan bounding box of a shape, `[x_min, y_min, x_max, y_max]`.
fn bounds(s: &Shape) -> [f64; 4] {
    match *s {
        Shape::Circle { c, r } => [c.x - r, c.y - r, c.x + r, c.y + r],
        Shape::Rect { c, ax, ay, hx, hy } => {
            let (ex, ey) = (
                (ax.x * hx).abs() + (ay.x * hy).abs(),
                (ax.y * hx).abs() + (ay.y * hy).abs(),
            );
            [c.x - ex, c.y - ey, c.x + ex, c.y + ey]
        }
    }
}

/// The static world of a run.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct World {
    shapes: Vec<(Shape, f64)>,
    /// Per shape, its floor-plan bounding box and height `[x_min, y_min, x_max, y_max, h]`:
    /// every query first rejects the shapes whose box its own box (or sphere) misses — four
    /// comparisons instead of the exact test, which the clutter course otherwise ran for every
    /// obstacle on every IR ray and every physics step (a quarter of a Scenario 2 run).
    boxes: Vec<[f64; 5]>,
    segments: Vec<SegmentRegion>,
}

impl World {
    /// From the scenario's obstacle and segment lists.
    pub fn new(obstacles: &[Obstacle], segments: &[SegmentRegion]) -> Self {
        let shapes = obstacles
            .iter()
            .map(|o| match *o {
                Obstacle::Cylinder {
                    center,
                    radius_m,
                    height_m,
                } => (
                    Shape::Circle {
                        c: Vector2::from(center),
                        r: radius_m,
                    },
                    height_m,
                ),
                Obstacle::Box {
                    center,
                    size_m,
                    yaw_deg,
                    height_m,
                } => {
                    let (s, c) = yaw_deg.to_radians().sin_cos();
                    (
                        Shape::Rect {
                            c: Vector2::from(center),
                            ax: Vector2::new(c, s),
                            ay: Vector2::new(-s, c),
                            hx: 0.5 * size_m[0],
                            hy: 0.5 * size_m[1],
                        },
                        height_m,
                    )
                }
                Obstacle::Wall {
                    from,
                    to,
                    thickness_m,
                    height_m,
                } => {
                    let (a, b) = (Vector2::from(from), Vector2::from(to));
                    let d = b - a;
                    let len = d.norm().max(1e-9);
                    let ax = d / len;
                    (
                        Shape::Rect {
                            c: 0.5 * (a + b),
                            ax,
                            ay: Vector2::new(-ax.y, ax.x),
                            hx: 0.5 * len,
                            hy: 0.5 * thickness_m,
                        },
                        height_m,
                    )
                }
            })
            .collect::<Vec<_>>();
        let boxes = shapes
            .iter()
            .map(|(s, h)| {
                let b = bounds(s);
                [b[0], b[1], b[2], b[3], *h]
            })
            .collect();
        Self {
            shapes,
            boxes,
            segments: segments.to_vec(),
        }
    }

    /// Shapes whose bounding box meets the box `[lo, hi]` grown by `margin` (floor plan) and
    /// whose top is not below `z_min`.
    #[inline]
    fn near(
        &self,
        lo: (f64, f64),
        hi: (f64, f64),
        z_min: f64,
        margin: f64,
    ) -> impl Iterator<Item = &(Shape, f64)> {
        self.shapes
            .iter()
            .zip(&self.boxes)
            .filter(move |(_, b)| {
                lo.0 - margin <= b[2]
                    && hi.0 + margin >= b[0]
                    && lo.1 - margin <= b[3]
                    && hi.1 + margin >= b[1]
                    && z_min <= b[4]
            })
            .map(|(s, _)| s)
    }

    /// The world of a scenario's course for `seed`: its obstacles plus its clutter.
    pub fn for_course(course: &CourseConfig, seed: u64) -> Self {
        let course = &course.resolved();
        Self::new(&Self::obstacles_for(course, seed), &course.segments)
    }

    /// The obstacles of a resolved course for `seed`: those listed plus its clutter, drawn from
    /// the run's clutter stream (for drawing the world a run flew in, heights included).
    pub fn obstacles_for(course: &CourseConfig, seed: u64) -> Vec<Obstacle> {
        let mut obstacles = course.obstacles.clone();
        if let Some(c) = &course.clutter {
            let mut rng = crate::rng::stream(seed, crate::rng::WORLD, crate::rng::Purpose::Clutter);
            obstacles.extend(c.place(&mut rng));
        }
        obstacles
    }

    /// The footprints, for drawing: (kind, parameters) as circles (cx, cy, r) and oriented
    /// rectangles (cx, cy, half x, half y, angle).
    pub fn footprints(&self) -> Vec<Footprint> {
        self.shapes
            .iter()
            .map(|(s, _)| match *s {
                Shape::Circle { c, r } => Footprint::Circle {
                    center: [c.x, c.y],
                    radius: r,
                },
                Shape::Rect { c, ax, hx, hy, .. } => Footprint::Rect {
                    center: [c.x, c.y],
                    half: [hx, hy],
                    angle: ax.y.atan2(ax.x),
                },
            })
            .collect()
    }

    /// No obstacles at all (fast paths skip every query).
    pub fn is_empty(&self) -> bool {
        self.shapes.is_empty()
    }

    /// Whether the straight segment a→b is blocked by an obstacle (line of sight, §5.1:
    /// occlusions of the relative sensing by clutter).
    pub fn blocked(&self, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
        self.near(
            (a.x.min(b.x), a.y.min(b.y)),
            (a.x.max(b.x), a.y.max(b.y)),
            a.z.min(b.z),
            0.0,
        )
        .any(|(s, h)| segment_hits(s, *h, a, b))
    }

    /// Pushes a body sphere of `radius` at `pos` out of every obstacle it penetrates and removes
    /// the velocity component into the surface (the UAV slides along). Returns `None` out of
    /// contact, else the impact speed: the largest velocity component into a touched surface
    /// before it was removed (0 for a sphere resting against or leaving the surface) \[m/s\].
    pub fn resolve_contact(
        &self,
        pos: &mut Vector3<f64>,
        vel: &mut Vector3<f64>,
        radius: f64,
    ) -> Option<f64> {
        let mut touched = None;
        let p = (pos.x, pos.y);
        for (s, _) in self.near(p, p, pos.z - radius, radius) {
            let (dist, n) = surface(s, &pos.xy());
            if dist < radius {
                let push = radius - dist;
                pos.x += n.x * push;
                pos.y += n.y * push;
                let vn = vel.x * n.x + vel.y * n.y;
                if vn < 0.0 {
                    vel.x -= vn * n.x;
                    vel.y -= vn * n.y;
                }
                touched = Some(touched.unwrap_or(0.0f64).max(-vn.min(0.0)));
            }
        }
        touched
    }

    /// Calls `f(clearance, outward normal)` for every obstacle whose surface is within `range`
    /// of the body sphere of `radius` at `pos` (clearance = distance from the footprint minus
    /// `radius`, negative in contact), skipping obstacles lower than the body: what a ring of
    /// short-range proximity sensors measures (`control::avoidance`).
    pub fn proximity(
        &self,
        pos: &Vector3<f64>,
        radius: f64,
        range: f64,
        mut f: impl FnMut(f64, Vector2<f64>),
    ) {
        let p = (pos.x, pos.y);
        for (s, _) in self.near(p, p, pos.z - radius, radius + range) {
            let (dist, n) = surface(s, &pos.xy());
            if dist - radius < range {
                f(dist - radius, n);
            }
        }
    }

    /// The named segment containing the floor point `p`, if any (first match in file order).
    pub fn segment_at(&self, p: &Vector2<f64>) -> Option<usize> {
        self.segments
            .iter()
            .position(|s| point_in_polygon(p, &s.polygon))
    }

    /// Distance from the floor point `p` to the nearest obstacle footprint \[m\] (negative
    /// inside one; infinite without obstacles).
    pub fn clearance(&self, p: &Vector2<f64>) -> f64 {
        self.shapes
            .iter()
            .map(|(s, _)| surface(s, p).0)
            .fold(f64::INFINITY, f64::min)
    }

    /// Segment names, in file order.
    pub fn segment_names(&self) -> impl Iterator<Item = &str> {
        self.segments.iter().map(|s| s.name.as_str())
    }
}

/// Whether the floor point `p` lies inside `poly` (even-odd rule).
pub fn point_in_polygon(p: &Vector2<f64>, poly: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = poly.len();
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        if (a[1] > p.y) != (b[1] > p.y) {
            let x = a[0] + (p.y - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p.x < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Whether segment a→b meets the extruded shape (footprint × [0, h]). The footprint test is
/// exact for circles and rectangles (slab method); the height test clips the parameter range to
/// the part of the segment below the top.
fn segment_hits(s: &Shape, h: f64, a: &Vector3<f64>, b: &Vector3<f64>) -> bool {
    let d = b - a;
    // Parameter interval where the segment is below the obstacle's top (and above the floor).
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (z0, dz, lo, hi) in [(a.z, d.z, 0.0, h)] {
        if dz.abs() < 1e-12 {
            if z0 < lo || z0 > hi {
                return false;
            }
        } else {
            let (ta, tb) = ((lo - z0) / dz, (hi - z0) / dz);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    if t0 > t1 {
        return false;
    }
    let a2 = a.xy();
    let d2 = d.xy();
    match *s {
        Shape::Circle { c, r } => {
            // Closest approach of the segment (restricted to [t0, t1]) to the centre.
            let dd = d2.norm_squared();
            let t = if dd > 1e-18 {
                ((c - a2).dot(&d2) / dd).clamp(t0, t1)
            } else {
                t0
            };
            (a2 + d2 * t - c).norm_squared() <= r * r
        }
        Shape::Rect { c, ax, ay, hx, hy } => {
            let o = a2 - c;
            for (axis, half) in [(ax, hx), (ay, hy)] {
                let (p0, dp) = (o.dot(&axis), d2.dot(&axis));
                if dp.abs() < 1e-12 {
                    if p0.abs() > half {
                        return false;
                    }
                } else {
                    let (ta, tb) = ((-half - p0) / dp, (half - p0) / dp);
                    t0 = t0.max(ta.min(tb));
                    t1 = t1.min(ta.max(tb));
                    if t0 > t1 {
                        return false;
                    }
                }
            }
            true
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn world() -> World {
        World::new(
            &[
                Obstacle::Cylinder {
                    center: [2.0, 0.0],
                    radius_m: 0.3,
                    height_m: 3.0,
                },
                Obstacle::Wall {
                    from: [0.0, 2.0],
                    to: [4.0, 2.0],
                    thickness_m: 0.1,
                    height_m: 3.0,
                },
                Obstacle::Box {
                    center: [-2.0, 0.0],
                    size_m: [1.0, 0.5],
                    yaw_deg: 90.0,
                    height_m: 0.5,
                },
            ],
            &[SegmentRegion {
                name: "gate".into(),
                polygon: vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            }],
        )
    }

    #[test]
    fn line_of_sight() {
        let w = world();
        let p = |x, y, z| Vector3::new(x, y, z);
        assert!(
            w.blocked(&p(0.0, 0.0, 1.0), &p(4.0, 0.0, 1.0)),
            "through the cylinder"
        );
        assert!(
            !w.blocked(&p(0.0, 0.5, 1.0), &p(4.0, 0.5, 1.0)),
            "beside it"
        );
        assert!(
            w.blocked(&p(1.0, 1.0, 1.0), &p(1.0, 3.0, 1.0)),
            "through the wall"
        );
        assert!(
            !w.blocked(&p(-1.0, 1.0, 1.0), &p(-1.0, 3.0, 1.0)),
            "past the wall's end"
        );
        // The low box only blocks rays that pass below its top (0.5 m).
        assert!(!w.blocked(&p(-3.0, 0.0, 1.0), &p(-1.0, 0.0, 1.0)));
        assert!(w.blocked(&p(-3.0, 0.0, 0.3), &p(-1.0, 0.0, 0.3)));
    }

    #[test]
    fn contact_slides_along_a_wall() {
        let w = world();
        let mut pos = Vector3::new(1.0, 1.9, 1.0);
        let mut vel = Vector3::new(0.5, 1.0, 0.0);
        // The impact speed is the velocity into the wall (1.0 m/s), the tangential 0.5 m/s not.
        assert_eq!(w.resolve_contact(&mut pos, &mut vel, 0.25), Some(1.0));
        // Pushed back to the surface (y = 2 − 0.05 − 0.25), normal velocity removed, tangential kept.
        assert!((pos.y - 1.70).abs() < 1e-9, "{pos}");
        assert!(vel.y.abs() < 1e-12 && (vel.x - 0.5).abs() < 1e-12, "{vel}");
        let mut pos = Vector3::new(2.0, -0.4, 1.0);
        let mut vel = Vector3::new(0.0, 1.0, 0.0);
        assert_eq!(w.resolve_contact(&mut pos, &mut vel, 0.25), Some(1.0));
        assert!(((pos.xy() - Vector2::new(2.0, 0.0)).norm() - 0.55).abs() < 1e-9);
        assert_eq!(vel.y, 0.0);
        // Free space: untouched.
        let mut pos = Vector3::new(0.0, 0.0, 1.0);
        let mut vel = Vector3::new(1.0, 0.0, 0.0);
        assert_eq!(w.resolve_contact(&mut pos, &mut vel, 0.25), None);
        // Touching while moving away from the surface: in contact, impact speed 0.
        let mut pos = Vector3::new(1.0, 1.9, 1.0);
        let mut vel = Vector3::new(0.0, -0.3, 0.0);
        assert_eq!(w.resolve_contact(&mut pos, &mut vel, 0.25), Some(0.0));
        assert_eq!(vel.y, -0.3, "a UAV leaving the surface keeps its velocity");
    }

    #[test]
    fn segments() {
        let w = world();
        assert_eq!(w.segment_at(&Vector2::new(0.5, 0.5)), Some(0));
        assert_eq!(w.segment_at(&Vector2::new(1.5, 0.5)), None);
    }
}
