//! The §7.2.4 Scenario 2 course (Fig 7.19c, L10325), parametric: `[course] kind = "scenario2"`
//! with `[course.scenario2]` ([`Scenario2Course`]). It generates the walls, the inner block, the
//! clutter field, the named segments (`start`, `bottleneck`, `curve1`, `curve2`, `clutter`,
//! `return`) and the centreline the teleoperator follows (`steering.teleop_course.path =
//! "course"`).
//!
//! **How the default is read from Fig 7.19c** (written before any M2 of this course was looked
//! at; the figure prints no numbers, so every length is \[chosen\]): a closed round trip of
//! about 70 m on a floor of 30 m × 24 m; a bottleneck narrower than the formation — a 2.8 m gap,
//! 3 m long, behind a funnel, for the 6-UAV arrowhead 3.4 m wide between its outer UAVs (3.9 m
//! with their bodies), so that it must distort to pass ("the formation had to be distorted in
//! order to pass through the small entrance", L10527–10528); two left curves, curve1 where the
//! formation can pass translating and curve2 into the return corridor, where the virtual
//! structure rotates it (L10519–10521); corridors 7 m wide (twice the formation's width) in the
//! curves and the return leg; and a field of thin poles (14 of radius 0.1 m, at least 1.2 m
//! apart, in 12 m × 5.5 m of the return corridor) that occludes the relative sensing
//! ("occasionally lose connections due to occlusions", L10522). This is the geometry the
//! hand-written course of earlier versions had; the curves, square-cornered there, are now
//! arcs: the centreline turns on a radius R of half the corridor width (3.5 m: curve2's
//! centreline arc is then centred on the inner block's corner) and each curve's outer wall is
//! rounded on R + 3.5 m. Nothing here was chosen by looking at M2; docs/SCENARIO2-COURSE.md
//! sweeps each unspecified parameter one at a time around this default.

use super::{ClutterConfig, Obstacle, SegmentRegion};
use crate::issue::ConfigIssue;
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// Half the corridor width in the curves and on the return leg \[m\] \[chosen: 3.5 m, the
/// corridors are twice the formation's 3.4 m width; see the module doc\].
pub const HALF_CORRIDOR_M: f64 = 3.5;
/// Angular step of the arcs (walls and centreline) \[rad\] \[chosen: 5°: a 7 m wall arc then sags
/// 7 mm between its chords\].
const ARC_STEP: f64 = 5.0 * PI / 180.0;

/// `[course.scenario2]`: the unspecified parameters of the Scenario 2 course (module doc).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scenario2Course {
    /// Width of the bottleneck's gap \[m\] \[chosen: 2.8 m, narrower than the 3.4 m arrowhead\].
    pub bottleneck_gap_m: f64,
    /// Radius of the course centreline in curve1 and curve2 \[m\] \[chosen: 3.5 m, half the
    /// corridor width\]; the curves' outer walls are rounded on R + 3.5 m, and the inner block's
    /// curve2 corner on R − 3.5 m when positive.
    pub curve_radius_m: f64,
    /// Number of poles in the clutter region \[chosen: 14, ≈ 0.21 per m² of its 66 m²\].
    pub clutter_count: usize,
    /// Pole radius \[m\] \[chosen: 0.1 m, "thin" poles\].
    pub pole_radius_m: f64,
}

impl Default for Scenario2Course {
    fn default() -> Self {
        Self {
            bottleneck_gap_m: 2.8,
            curve_radius_m: 3.5,
            clutter_count: 14,
            pole_radius_m: 0.1,
        }
    }
}

/// The clutter region `[x_min, y_min, x_max, y_max]` \[m\] \[chosen, module doc\].
pub const CLUTTER_REGION: [f64; 4] = [1.0, 12.0, 13.0, 17.5];

fn wall(a: Vector2<f64>, b: Vector2<f64>) -> Obstacle {
    Obstacle::Wall {
        from: [a.x, a.y],
        to: [b.x, b.y],
        thickness_m: 0.1,
        height_m: 3.0,
    }
}

/// Points of the arc about `c` of radius `r` from angle `a0` to `a1` (both ends included).
fn arc(c: Vector2<f64>, r: f64, a0: f64, a1: f64) -> Vec<Vector2<f64>> {
    let n = (((a1 - a0).abs() / ARC_STEP).ceil() as usize).max(1);
    (0..=n)
        .map(|k| {
            let a = a0 + (a1 - a0) * k as f64 / n as f64;
            c + Vector2::new(a.cos(), a.sin()) * r
        })
        .collect()
}

fn rect(x0: f64, y0: f64, x1: f64, y1: f64) -> Obstacle {
    Obstacle::Box {
        center: [0.5 * (x0 + x1), 0.5 * (y0 + y1)],
        size_m: [x1 - x0, y1 - y0],
        yaw_deg: 0.0,
        height_m: 3.0,
    }
}

impl Scenario2Course {
    /// Semantic checks, keys relative to the section.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut out = Vec::new();
        let g = self.bottleneck_gap_m;
        if !(g.is_finite() && g > 0.0 && g < 12.0) {
            out.push(ConfigIssue::new(
                "bottleneck_gap_m",
                "a gap in (0, 12) m (the funnel opens to 12 m)",
                g.to_string(),
            ));
        }
        let r = self.curve_radius_m;
        if !(r.is_finite() && r > 0.0 && r <= 7.0) {
            out.push(ConfigIssue::new(
                "curve_radius_m",
                "a radius in (0, 7] m (the outer walls round on R + 3.5 m within the floor)",
                r.to_string(),
            ));
        }
        if self.clutter_count > 200 {
            out.push(ConfigIssue::new(
                "clutter_count",
                "at most 200 poles",
                self.clutter_count.to_string(),
            ));
        }
        let p = self.pole_radius_m;
        if !(p.is_finite() && p > 0.0 && p < 1.0) {
            out.push(ConfigIssue::new(
                "pole_radius_m",
                "a radius in (0, 1) m",
                p.to_string(),
            ));
        }
        out
    }

    /// The fixed obstacles: bottleneck and funnel, outer walls with their rounded curves, the
    /// inner block between the outbound and return legs.
    pub fn obstacles(&self) -> Vec<Obstacle> {
        let v = Vector2::new;
        let h = 0.5 * self.bottleneck_gap_m;
        let mut out = vec![
            // Bottleneck: the gap between two 3 m walls at x = 10..13; the funnel walls are
            // angled so that a UAV pushed against them slides towards the gap.
            wall(v(10.0, h), v(13.0, h)),
            wall(v(10.0, -h), v(13.0, -h)),
            wall(v(10.0, h), v(6.5, 6.0)),
            wall(v(10.0, -h), v(6.5, -6.0)),
        ];
        let r = self.curve_radius_m;
        let ro = r + HALF_CORRIDOR_M;
        // Outer wall: y = −6 from the bottleneck, curve1's arc, x = 24, curve2's arc, y = 18.
        let mut outer = vec![v(13.0, -6.0)];
        outer.extend(arc(v(24.0 - ro, -6.0 + ro), ro, -FRAC_PI_2, 0.0));
        outer.extend(arc(v(24.0 - ro, 18.0 - ro), ro, 0.0, FRAC_PI_2));
        outer.push(v(-6.0, 18.0));
        out.extend(outer.windows(2).map(|w| wall(w[0], w[1])));
        // The inner block [−1, 17] × [6, 11]; its curve2 corner rounded on R − 3.5 m.
        let a = r - HALF_CORRIDOR_M;
        if a > 1e-9 {
            out.push(rect(-1.0, 6.0, 17.0 - a, 11.0));
            out.push(rect(17.0 - a, 6.0, 17.0, 11.0 - a));
            out.push(Obstacle::Cylinder {
                center: [17.0 - a, 11.0 - a],
                radius_m: a,
                height_m: 3.0,
            });
        } else {
            out.push(rect(-1.0, 6.0, 17.0, 11.0));
        }
        out
    }

    /// The clutter field (placed per seed by [`ClutterConfig::place`]).
    pub fn clutter(&self) -> ClutterConfig {
        ClutterConfig {
            region: CLUTTER_REGION,
            count: self.clutter_count,
            radius_m: self.pole_radius_m,
            height_m: 3.0,
            min_gap_m: 1.2,
        }
    }

    /// The named segments (regions of the floor plan located by the true formation centre).
    pub fn segments(&self) -> Vec<SegmentRegion> {
        let seg = |name: &str, x0: f64, y0: f64, x1: f64, y1: f64| SegmentRegion {
            name: name.into(),
            polygon: vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]],
        };
        vec![
            seg("start", -6.0, -6.0, 10.0, 6.0),
            seg("bottleneck", 10.0, -6.0, 13.0, 6.0),
            seg("curve1", 13.0, -6.0, 24.0, 6.0),
            seg("curve2", 13.0, 6.0, 24.0, 18.0),
            seg("clutter", -1.0, 11.0, 13.0, 18.0),
            seg("return", -6.0, 6.0, -1.0, 18.0),
        ]
    }

    /// The centreline, from the start (0, 0) heading +x round the course back to it: through
    /// the bottleneck along y = 0, curve1 and curve2 on `curve_radius_m`, the return corridor
    /// along y = 14.5 and x = −3.5 with its two left turns on the corridor's half-width.
    pub fn centreline(&self) -> Vec<Vector2<f64>> {
        let v = Vector2::new;
        let r = self.curve_radius_m;
        let (xr, yr) = (24.0 - HALF_CORRIDOR_M, 18.0 - HALF_CORRIDOR_M);
        let q = HALF_CORRIDOR_M;
        let mut p = vec![v(0.0, 0.0)];
        p.extend(arc(v(xr - r, r), r, -FRAC_PI_2, 0.0));
        p.extend(arc(v(xr - r, yr - r), r, 0.0, FRAC_PI_2));
        p.extend(arc(v(0.0, yr - q), q, FRAC_PI_2, PI));
        p.extend(arc(v(0.0, q), q, PI, 1.5 * PI));
        p.dedup_by(|a, b| (*a - *b).norm() < 1e-9);
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::world::World;

    #[test]
    fn the_default_course_keeps_the_hand_read_bottleneck_block_and_segments() {
        let c = Scenario2Course::default();
        let obs = c.obstacles();
        assert_eq!(
            obs[0],
            wall(Vector2::new(10.0, 1.4), Vector2::new(13.0, 1.4))
        );
        assert_eq!(obs.last(), Some(&rect(-1.0, 6.0, 17.0, 11.0)));
        let segs = c.segments();
        let names: Vec<&str> = segs.iter().map(|s| s.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "start",
                "bottleneck",
                "curve1",
                "curve2",
                "clutter",
                "return"
            ]
        );
    }

    #[test]
    fn the_centreline_is_a_closed_loop_clear_of_every_wall() {
        for r in [2.0, 3.5, 5.0] {
            let c = Scenario2Course {
                curve_radius_m: r,
                ..Default::default()
            };
            let w = World::new(&c.obstacles(), &c.segments());
            let corners = c.centreline();
            assert!((corners[0] - corners[corners.len() - 1]).norm() < 1e-9);
            let len: f64 = corners.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
            // Sampled every 0.25 m.
            let line: Vec<Vector2<f64>> = corners
                .windows(2)
                .flat_map(|p| {
                    let n = ((p[1] - p[0]).norm() / 0.25).ceil().max(1.0) as usize;
                    (0..n).map(move |k| p[0] + (p[1] - p[0]) * (k as f64 / n as f64))
                })
                .collect();
            assert!((60.0..80.0).contains(&len), "R = {r}: {len} m");
            // Every centreline point keeps the formation's half-width (1.7 m) plus a body
            // clear of the walls, except in the funnel and the bottleneck (narrower than the
            // formation by design): 1.95 m.
            for p in line
                .iter()
                .filter(|p| !(6.5..15.0).contains(&p.x) || p.y.abs() > 3.0)
            {
                let d = w.clearance(p);
                assert!(d > 1.95, "R = {r}: {p} only {d:.2} m from a wall");
            }
            // Every segment is visited, in the course's order.
            let mut seen: Vec<usize> = Vec::new();
            for p in &line {
                if let Some(s) = w.segment_at(p)
                    && seen.last() != Some(&s)
                {
                    seen.push(s);
                }
            }
            assert_eq!(seen, [0, 1, 2, 3, 4, 5, 0], "R = {r}");
        }
    }

    #[test]
    fn every_swept_clutter_field_is_placed_in_full() {
        // docs/SCENARIO2-COURSE.md sweeps 7–21 poles of radius 0.05–0.2 m: the rejection
        // sampler must place all of them on every seed of the sweeps, or a cell would fly a
        // sparser field than its label says.
        for (count, r) in [(21, 0.1), (14, 0.2), (14, 0.05), (7, 0.1)] {
            let c = Scenario2Course {
                clutter_count: count,
                pole_radius_m: r,
                ..Default::default()
            }
            .clutter();
            for seed in (0..40).chain(1000..1040) {
                let mut rng =
                    crate::rng::stream(seed, crate::rng::WORLD, crate::rng::Purpose::Clutter);
                assert_eq!(
                    c.place(&mut rng).len(),
                    count,
                    "{count} × {r} m, seed {seed}"
                );
            }
        }
    }

    #[test]
    fn validation_names_the_key() {
        let c = Scenario2Course {
            curve_radius_m: 9.0,
            pole_radius_m: 0.0,
            ..Default::default()
        };
        let keys: Vec<String> = c.issues().into_iter().map(|i| i.key).collect();
        assert_eq!(keys, ["curve_radius_m", "pole_radius_m"]);
    }
}
