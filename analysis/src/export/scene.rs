//! The geometry `formation export` draws, as coloured points (the `foxglove.PointCloud` that
//! both Foxglove's 3D panel and Rerun's importer show as points): the world a run flew in
//! (obstacles with their heights, course segments on the floor), a UAV's marker, a sensor's field
//! of view, and sampled lines (edges, estimate-to-truth links). Points rather than
//! `foxglove.SceneUpdate` primitives because Rerun maps no `SceneUpdate` onto its own types
//! (docs/CONTRACT.md "formation export").

use super::proto::Point;
use engine::config::{CourseConfig, FormationConfig, SensorConfig, SensorKind};
use engine::world::{Obstacle, World};

/// The parts of a resolved scenario that the export draws, read with the engine's own types
/// (the other tables are skipped, as in `plots::data`).
#[derive(Debug, Default, serde::Deserialize)]
#[serde(default)]
pub struct Drawn {
    /// `[formation]`.
    pub formation: FormationConfig,
    /// `[course]`.
    pub course: CourseConfig,
    /// `[sensor]`.
    pub sensor: SensorConfig,
}

/// Spacing of the points along a drawn line \[m\] \[chosen: dense enough to read as a line at
/// the formation's scale of metres, sparse enough to keep a 200 s run's file in megabytes\].
pub const STEP_M: f64 = 0.1;

/// Colours per UAV \[chosen: the Tableau-10 palette, as the static plots use\].
pub const PALETTE: [[u8; 3]; 10] = [
    [31, 119, 180],
    [255, 127, 14],
    [44, 160, 44],
    [214, 39, 40],
    [148, 103, 189],
    [140, 86, 75],
    [227, 119, 194],
    [127, 127, 127],
    [188, 189, 34],
    [23, 190, 207],
];

/// UAV `i`'s colour with alpha `a`.
pub fn uav_colour(i: usize, a: u8) -> [u8; 4] {
    let [r, g, b] = PALETTE[i % PALETTE.len()];
    [r, g, b, a]
}

/// Range error → colour: green at 0, yellow at half of `full_m`, red from `full_m` on.
pub fn error_colour(err_m: f64, full_m: f64, a: u8) -> [u8; 4] {
    let x = (err_m.abs() / full_m).clamp(0.0, 1.0);
    let r = (255.0 * (2.0 * x).min(1.0)) as u8;
    let g = (255.0 * (2.0 - 2.0 * x).min(1.0)) as u8;
    [r, g, 0, a]
}

fn pt(p: [f64; 3], rgba: [u8; 4]) -> Point {
    Point {
        p: [p[0] as f32, p[1] as f32, p[2] as f32],
        rgba,
    }
}

/// Points from `a` to `b` every `step` (both ends included).
pub fn line(out: &mut Vec<Point>, a: [f64; 3], b: [f64; 3], step: f64, rgba: [u8; 4]) {
    let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    let n = ((len / step).ceil() as usize).max(1);
    for k in 0..=n {
        let s = k as f64 / n as f64;
        out.push(pt(
            [a[0] + s * d[0], a[1] + s * d[1], a[2] + s * d[2]],
            rgba,
        ));
    }
}

/// A horizontal arc of radius `r` about `c` from angle `a0` to `a1` \[rad\].
pub fn arc(out: &mut Vec<Point>, c: [f64; 3], r: f64, a0: f64, a1: f64, step: f64, rgba: [u8; 4]) {
    let n = (((a1 - a0).abs() * r / step).ceil() as usize).max(2);
    for k in 0..=n {
        let a = a0 + (a1 - a0) * k as f64 / n as f64;
        out.push(pt([c[0] + r * a.cos(), c[1] + r * a.sin(), c[2]], rgba));
    }
}

/// A closed floor polygon at height `z`.
fn polygon(out: &mut Vec<Point>, poly: &[[f64; 2]], z: f64, step: f64, rgba: [u8; 4]) {
    for k in 0..poly.len() {
        let (a, b) = (poly[k], poly[(k + 1) % poly.len()]);
        line(out, [a[0], a[1], z], [b[0], b[1], z], step, rgba);
    }
}

/// A vertical prism over the floor polygon `poly`, `h` high: both outlines and the edges.
fn prism(out: &mut Vec<Point>, poly: &[[f64; 2]], h: f64, rgba: [u8; 4]) {
    polygon(out, poly, 0.0, STEP_M, rgba);
    polygon(out, poly, h, STEP_M, rgba);
    for v in poly {
        line(out, [v[0], v[1], 0.0], [v[0], v[1], h], STEP_M, rgba);
    }
}

/// The four floor corners of a rectangle centred at `c`, half sizes `half`, rotated by `yaw`.
fn rectangle(c: [f64; 2], half: [f64; 2], yaw: f64) -> [[f64; 2]; 4] {
    let (s, co) = yaw.sin_cos();
    [[1.0, 1.0], [-1.0, 1.0], [-1.0, -1.0], [1.0, -1.0]].map(|[u, v]| {
        let (x, y) = (u * half[0], v * half[1]);
        [c[0] + co * x - s * y, c[1] + s * x + co * y]
    })
}

/// The world of a run: every obstacle (its clutter drawn from the run's seed as the engine
/// does) as an outlined prism, grey, and every course segment as a floor outline, blue.
pub fn world(drawn: &Drawn, seed: u64) -> Vec<Point> {
    let course = drawn.course.resolved();
    let mut out = Vec::new();
    let grey = [150, 150, 150, 255];
    for o in World::obstacles_for(&course, seed) {
        match o {
            Obstacle::Cylinder {
                center,
                radius_m,
                height_m,
            } => {
                let c = [center[0], center[1]];
                let n = ((std::f64::consts::TAU * radius_m / STEP_M).ceil() as usize).max(8);
                let ring: Vec<[f64; 2]> = (0..n)
                    .map(|k| {
                        let a = std::f64::consts::TAU * k as f64 / n as f64;
                        [c[0] + radius_m * a.cos(), c[1] + radius_m * a.sin()]
                    })
                    .collect();
                polygon(&mut out, &ring, 0.0, STEP_M, grey);
                polygon(&mut out, &ring, height_m, STEP_M, grey);
                for v in ring.iter().step_by((n / 4).max(1)) {
                    line(
                        &mut out,
                        [v[0], v[1], 0.0],
                        [v[0], v[1], height_m],
                        STEP_M,
                        grey,
                    );
                }
            }
            Obstacle::Box {
                center,
                size_m,
                yaw_deg,
                height_m,
            } => {
                let r = rectangle(
                    center,
                    [size_m[0] / 2.0, size_m[1] / 2.0],
                    yaw_deg.to_radians(),
                );
                prism(&mut out, &r, height_m, grey);
            }
            Obstacle::Wall {
                from,
                to,
                thickness_m,
                height_m,
            } => {
                let c = [(from[0] + to[0]) / 2.0, (from[1] + to[1]) / 2.0];
                let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
                let half = [(dx * dx + dy * dy).sqrt() / 2.0, thickness_m / 2.0];
                prism(&mut out, &rectangle(c, half, dy.atan2(dx)), height_m, grey);
            }
        }
    }
    for s in &course.segments {
        polygon(&mut out, &s.polygon, 0.0, STEP_M, [60, 110, 220, 255]);
    }
    out
}

/// A UAV's marker in its own frame (x forward): the four arms of the X frame, ±45° and ±135°
/// from the nose (`sensors/camera/marker.rs`), and a nose line, in its colour.
pub fn uav_marker(out: &mut Vec<Point>, rgba: [u8; 4]) {
    // [chosen] arms 0.17 m (the arm in `course.body_radius_m`'s note), nose line 0.35 m.
    let arm = 0.17;
    for a in [45.0f64, 135.0, 225.0, 315.0] {
        let (s, c) = a.to_radians().sin_cos();
        line(out, [0.0; 3], [arm * c, arm * s, 0.0], 0.085, rgba);
    }
    line(out, [0.0; 3], [0.35, 0.0, 0.0], 0.0875, rgba);
}

/// The sensor's field of view in the UAV's flying frame L (x forward along its heading):
/// the camera's frustum (horizontal FOV of its resolved focal length, Eq 5.9, and the vertical
/// one of its image height) out to `sensor.max_range_m`; the ideal sensor's horizontal wedge
/// when its FOV is limited; otherwise (IR, whose receivers cover the horizon, or an unlimited
/// ideal sensor) the circle of its range.
pub fn fov(sensor: &SensorConfig, rgba: [u8; 4]) -> Vec<Point> {
    let r = sensor.max_range_m;
    let step = 0.25;
    let mut out = Vec::new();
    let wedge = |out: &mut Vec<Point>, h: f64| {
        let (s, c) = h.sin_cos();
        line(out, [0.0; 3], [r * c, r * s, 0.0], step, rgba);
        line(out, [0.0; 3], [r * c, -r * s, 0.0], step, rgba);
        arc(out, [0.0; 3], r, -h, h, step, rgba);
    };
    match sensor.kind {
        SensorKind::Camera => {
            let cam = &sensor.camera;
            let f = cam.resolved_focal_px();
            let th = (0.5 * cam.width_px as f64 / f).atan();
            let tv = (0.5 * cam.height_px as f64 / f).atan();
            // Corners at range r along the optical axis (body +x, level: roll and pitch are not
            // in the trace).
            let (y, z) = (r * th.tan(), r * tv.tan());
            let corners = [[r, y, z], [r, -y, z], [r, -y, -z], [r, y, -z]];
            for k in 0..4 {
                line(&mut out, [0.0; 3], corners[k], step, rgba);
                line(&mut out, corners[k], corners[(k + 1) % 4], step, rgba);
            }
        }
        SensorKind::Ideal if sensor.ideal.hfov_deg.is_some() => {
            wedge(
                &mut out,
                0.5 * sensor.ideal.hfov_deg.unwrap_or(360.0).to_radians(),
            );
        }
        _ => arc(
            &mut out,
            [0.0; 3],
            r,
            0.0,
            std::f64::consts::TAU,
            step,
            rgba,
        ),
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_line_has_its_ends_and_even_spacing() {
        let mut v = Vec::new();
        line(&mut v, [0.0; 3], [1.0, 0.0, 0.0], 0.25, [0; 4]);
        assert_eq!(v.len(), 5);
        assert_eq!(v[0].p, [0.0, 0.0, 0.0]);
        assert_eq!(v[4].p, [1.0, 0.0, 0.0]);
    }

    #[test]
    fn error_colours_run_green_to_red() {
        assert_eq!(error_colour(0.0, 0.5, 255), [0, 255, 0, 255]);
        assert_eq!(error_colour(0.25, 0.5, 255), [255, 255, 0, 255]);
        assert_eq!(error_colour(9.0, 0.5, 255), [255, 0, 0, 255]);
    }

    #[test]
    fn the_camera_frustum_spans_its_fov() {
        let mut s = SensorConfig {
            kind: SensorKind::Camera,
            ..SensorConfig::default()
        };
        s.max_range_m = 4.0;
        let pts = fov(&s, [0; 4]);
        let hfov = s.camera.resolved_hfov_deg().to_radians();
        let widest = pts
            .iter()
            .map(|q| (q.p[1] as f64).atan2(q.p[0] as f64).abs())
            .fold(0.0, f64::max);
        assert!(
            (widest - hfov / 2.0).abs() < 1e-5,
            "{widest} vs {}",
            hfov / 2.0
        );
    }
}
