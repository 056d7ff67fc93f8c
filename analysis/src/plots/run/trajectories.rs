//! The top view of one run (Fig 7.13b / 7.17 / 7.19b,c): every UAV's path, the UAVs as oriented
//! triangles at snapshot instants with the designed edges between them, the formation centre,
//! obstacles, course segments and goals.

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::super::canvas::{
    self, Area, DrawResult, Figure, Mark, colour, finite_runs, font, padded_range,
};
use super::{LEGEND_W, MARGIN, RunData, X_LABEL_H, Y_LABEL_W, title_area};
use crate::AnalysisError;
use engine::world::Footprint;

fn circle_poly(c: [f64; 2], r: f64) -> Vec<(f64, f64)> {
    (0..32)
        .map(|k| {
            let a = std::f64::consts::TAU * k as f64 / 32.0;
            (c[0] + r * a.cos(), c[1] + r * a.sin())
        })
        .collect()
}

fn footprint_poly(f: &Footprint) -> Vec<(f64, f64)> {
    match *f {
        Footprint::Circle { center, radius } => circle_poly(center, radius),
        Footprint::Rect {
            center,
            half,
            angle,
        } => {
            let (s, c) = angle.sin_cos();
            [(1.0, 1.0), (-1.0, 1.0), (-1.0, -1.0), (1.0, -1.0)]
                .iter()
                .map(|&(u, v)| {
                    let (dx, dy) = (u * half[0], v * half[1]);
                    (center[0] + c * dx - s * dy, center[1] + s * dx + c * dy)
                })
                .collect()
        }
    }
}

/// The top view of one run (Fig 7.13b / 7.17 / 7.19b,c).
struct Trajectories<'a> {
    d: &'a RunData<'a>,
    x: (f64, f64),
    y: (f64, f64),
    size: (u32, u32),
    snapshots: Vec<usize>,
}

/// Snapshot instants: `count` evenly spaced sample indices, first and last included.
fn snapshot_indices(len: usize, count: usize) -> Vec<usize> {
    if len == 0 {
        return Vec::new();
    }
    if len <= count {
        return (0..len).collect();
    }
    let mut v: Vec<usize> = (0..count)
        .map(|k| ((len - 1) as f64 * k as f64 / (count - 1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

impl<'a> Trajectories<'a> {
    fn new(d: &'a RunData<'a>) -> Self {
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        for s in &d.series.samples {
            xs.extend(s.iter().map(|p| p.x));
            ys.extend(s.iter().map(|p| p.y));
        }
        let (tx, ty) = (padded_range(xs.clone(), 0.0), padded_range(ys.clone(), 0.0));
        // Obstacles and segments near the flight (within 3 m of its box) widen the view.
        let near_box =
            |x: f64, y: f64| x > tx.0 - 3.0 && x < tx.1 + 3.0 && y > ty.0 - 3.0 && y < ty.1 + 3.0;
        for f in &d.scene.footprints {
            let p = footprint_poly(f);
            if p.iter().any(|&(x, y)| near_box(x, y)) {
                xs.extend(p.iter().map(|q| q.0));
                ys.extend(p.iter().map(|q| q.1));
            }
        }
        for (_, poly) in &d.scene.segments {
            xs.extend(poly.iter().map(|q| q[0]));
            ys.extend(poly.iter().map(|q| q[1]));
        }
        for &(gx, gy, _) in &d.scene.goals {
            xs.push(gx);
            ys.push(gy);
        }
        let (mut x, mut y) = (padded_range(xs, 0.06), padded_range(ys, 0.06));
        // Equal scales: the plot area's pixel ratio follows the data, within limits.
        let pw = 820.0;
        let (dx, dy) = (x.1 - x.0, y.1 - y.0);
        let ph = (pw * dy / dx).clamp(360.0, 820.0);
        let want = ph / pw; // dy / dx
        if dy / dx < want {
            let extra = want * dx - dy;
            y = (y.0 - extra / 2.0, y.1 + extra / 2.0);
        } else {
            let extra = dy / want - dx;
            x = (x.0 - extra / 2.0, x.1 + extra / 2.0);
        }
        let w = pw as u32 + Y_LABEL_W + 2 * MARGIN + LEGEND_W;
        let h = ph as u32 + X_LABEL_H + 2 * MARGIN + 56;
        Self {
            d,
            x,
            y,
            size: (w, h),
            snapshots: snapshot_indices(d.series.t.len(), 5),
        }
    }
}

impl Figure for Trajectories<'_> {
    fn size(&self) -> (u32, u32) {
        self.size
    }

    fn draw(&self, root: &Area) -> DrawResult {
        let d = self.d;
        let body = title_area(
            root,
            "Trajectories, top view (cf. thesis Fig 7.13b / 7.17 / 7.19b,c)",
            &d.label(),
        )?;
        let (left, right) = body.split_horizontally(self.size.0 - LEGEND_W);
        let mut chart = ChartBuilder::on(&left)
            .margin(MARGIN)
            .x_label_area_size(X_LABEL_H)
            .y_label_area_size(Y_LABEL_W)
            .build_cartesian_2d(self.x.0..self.x.1, self.y.0..self.y.1)?;
        chart
            .configure_mesh()
            .x_desc("x [m]")
            .y_desc("y [m]")
            .label_style(font(14.0))
            .axis_desc_style(font(15.0))
            .max_light_lines(2)
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        let grey = RGBColor(150, 150, 150);
        // Course segments (outlined, named) and obstacles (filled).
        for (name, poly) in &d.scene.segments {
            let mut p: Vec<(f64, f64)> = poly.iter().map(|q| (q[0], q[1])).collect();
            if let Some(&f) = p.first() {
                p.push(f);
            }
            chart.draw_series(std::iter::once(PathElement::new(
                p.clone(),
                RGBColor(120, 170, 120).stroke_width(1),
            )))?;
            let n = poly.len().max(1) as f64;
            let cx = poly.iter().map(|q| q[0]).sum::<f64>() / n;
            let cy = poly.iter().map(|q| q[1]).sum::<f64>() / n;
            chart.draw_series(std::iter::once(Text::new(
                name.clone(),
                (cx, cy),
                font(13.0).color(&RGBColor(60, 130, 60)),
            )))?;
        }
        for f in &d.scene.footprints {
            chart.draw_series(std::iter::once(Polygon::new(
                footprint_poly(f),
                grey.filled(),
            )))?;
        }
        // Goals: a cross, a heading tick and the name.
        let arrow = 0.05 * (self.x.1 - self.x.0);
        for (k, &(gx, gy, h)) in d.scene.goals.iter().enumerate() {
            let r = 0.3 * arrow;
            let c = RGBColor(128, 0, 128);
            chart.draw_series([
                PathElement::new(vec![(gx - r, gy - r), (gx + r, gy + r)], c.stroke_width(2)),
                PathElement::new(vec![(gx - r, gy + r), (gx + r, gy - r)], c.stroke_width(2)),
                PathElement::new(
                    vec![
                        (gx, gy),
                        (
                            gx + arrow * h.to_radians().cos(),
                            gy + arrow * h.to_radians().sin(),
                        ),
                    ],
                    c.stroke_width(1),
                ),
            ])?;
            chart.draw_series(std::iter::once(Text::new(
                format!("g{k}"),
                (gx + r, gy + r),
                font(14.0).color(&c),
            )))?;
        }
        // Paths.
        for (i, s) in d.series.samples.iter().enumerate() {
            let pts: Vec<(f64, f64)> = s.iter().map(|p| (p.x, p.y)).collect();
            for run in finite_runs(&pts, f64::INFINITY) {
                chart.draw_series(LineSeries::new(run, colour(i).stroke_width(2)))?;
            }
        }
        let centre = d.centre();
        for run in finite_runs(&centre, f64::INFINITY) {
            chart.draw_series(DashedLineSeries::new(run, 6, 5, BLACK.stroke_width(1)))?;
        }
        // Snapshots: designed edges, then the UAVs as black triangles pointing along the yaw.
        let tri = 0.012 * (self.x.1 - self.x.0).max(self.y.1 - self.y.0);
        for (n, &k) in self.snapshots.iter().enumerate() {
            for (i, j) in d.scene.spec.edges() {
                let (Some(a), Some(b)) = (d.series.samples.get(i), d.series.samples.get(j)) else {
                    continue;
                };
                let (a, b) = (a[k], b[k]);
                if [a.x, a.y, b.x, b.y].iter().all(|v| v.is_finite()) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![(a.x, a.y), (b.x, b.y)],
                        RGBColor(170, 170, 170).stroke_width(1),
                    )))?;
                }
            }
            for s in &d.series.samples {
                let p = s[k];
                if !(p.x.is_finite() && p.y.is_finite() && p.yaw_deg.is_finite()) {
                    continue;
                }
                let (sn, cs) = p.yaw_deg.to_radians().sin_cos();
                let pt =
                    |u: f64, v: f64| (p.x + tri * (cs * u - sn * v), p.y + tri * (sn * u + cs * v));
                chart.draw_series(std::iter::once(Polygon::new(
                    vec![pt(1.2, 0.0), pt(-0.8, 0.7), pt(-0.8, -0.7)],
                    BLACK.filled(),
                )))?;
            }
            let (cx, cy) = centre[k];
            if cx.is_finite() && cy.is_finite() {
                chart.draw_series(std::iter::once(Text::new(
                    format!("({})", n + 1),
                    (cx + 1.5 * tri, cy + 2.5 * tri),
                    font(14.0),
                )))?;
            }
        }
        let mut entries: Vec<(String, Mark)> = (0..d.series.samples.len())
            .map(|i| (format!("UAV {i}"), Mark::Line(colour(i), 2)))
            .collect();
        entries.push(("formation centre".into(), Mark::Dashed(BLACK, 1)));
        entries.push(("UAV heading (yaw)".into(), Mark::Triangle(BLACK)));
        entries.push((
            "designed edges".into(),
            Mark::Line(RGBColor(170, 170, 170), 1),
        ));
        if !d.scene.footprints.is_empty() {
            entries.push(("obstacle".into(), Mark::Patch(grey)));
        }
        if !d.scene.segments.is_empty() {
            entries.push((
                "course segment".into(),
                Mark::Line(RGBColor(120, 170, 120), 1),
            ));
        }
        if !d.scene.goals.is_empty() {
            entries.push(("goal (heading)".into(), Mark::Cross(RGBColor(128, 0, 128))));
        }
        entries.push((String::new(), Mark::Text));
        entries.push(("snapshots at".into(), Mark::Text));
        for (n, &k) in self.snapshots.iter().enumerate() {
            entries.push((
                format!("({}) t = {:.1} s", n + 1, d.series.t[k]),
                Mark::Text,
            ));
        }
        canvas::legend(&right, "", &entries)
    }
}

/// Writes the trajectory top view (Fig 7.13b / 7.17 / 7.19b,c analogue) as `out/NAME.{png,svg}`.
pub fn trajectories(d: &RunData, out: &Path, name: &str) -> Result<Vec<PathBuf>, AnalysisError> {
    canvas::save(&Trajectories::new(d), out, name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn snapshots_include_both_ends() {
        assert_eq!(snapshot_indices(10, 5), vec![0, 2, 5, 7, 9]);
    }
}
