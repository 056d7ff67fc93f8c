//! Per-run figures from `series` (thesis §7.2.1–§7.2.4):
//! - [`trajectories`]: top view of every UAV's path, UAVs as oriented triangles at snapshot
//!   instants with the designed edges between them, the formation centre, obstacles, course
//!   segments and goals (Fig 7.13b, 7.17, 7.19b,c);
//! - [`range_errors`]: |e_ij − e_ij,d| of every designed pair over time with the recorded
//!   instantaneous M1 (Fig 7.14, 7.15, 7.18a);
//! - [`bearings`]: the measured bearings of each UAV's aperture pair and its aperture against the
//!   desired one (Fig 7.16);
//! - [`estimates`]: the external system's formation centre and heading and each UAV's
//!   formation-heading estimate against the truth (Fig 7.18b,c).
//!
//! The true formation heading is reconstructed as the rotation that best maps the desired
//! positions in F onto the centred true positions (2-D Procrustes: θ = atan2(Σ p×q, Σ p·q)
//! over the UAVs, p desired in F, q = true − centre), which is the x axis of F in the world
//! whatever the UAVs' distortions; the true centre is the mean of the UAVs' positions (F is
//! centred on the geometric centre).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::canvas::{
    self, Area, DrawResult, Figure, Mark, colour, finite_runs, font, padded_range,
};
use super::data::{RunInfo, Scene, Series};
use crate::AnalysisError;
use engine::world::Footprint;

/// One run ready to draw.
pub struct RunData<'a> {
    /// Its `runs` row.
    pub run: &'a RunInfo,
    /// Its series.
    pub series: &'a Series,
    /// Its resolved scenario.
    pub scene: &'a Scene,
}

impl RunData<'_> {
    fn label(&self) -> String {
        format!(
            "{}, {}, N = {}, seed {}",
            self.run.scenario,
            self.run.steering.replace('_', "-"),
            self.run.n_uav,
            self.run.seed
        )
    }

    fn n(&self) -> usize {
        self.series.samples.len().min(self.scene.spec.n())
    }

    /// True centre per time (mean of the finite positions).
    pub fn centre(&self) -> Vec<(f64, f64)> {
        (0..self.series.t.len())
            .map(|k| {
                let (mut sx, mut sy, mut c) = (0.0, 0.0, 0.0);
                for s in &self.series.samples {
                    if s[k].x.is_finite() && s[k].y.is_finite() {
                        sx += s[k].x;
                        sy += s[k].y;
                        c += 1.0;
                    }
                }
                if c > 0.0 {
                    (sx / c, sy / c)
                } else {
                    (f64::NAN, f64::NAN)
                }
            })
            .collect()
    }

    /// True formation heading per time [deg], unwrapped (see the module notes).
    pub fn true_heading_deg(&self) -> Vec<f64> {
        let centre = self.centre();
        let mut out = Vec::with_capacity(centre.len());
        let mut prev: Option<f64> = None;
        for (k, &(cx, cy)) in centre.iter().enumerate() {
            let (mut cross, mut dot) = (0.0, 0.0);
            let mut all = self.n() >= 2;
            for i in 0..self.n() {
                let s = self.series.samples[i][k];
                if !(s.x.is_finite() && s.y.is_finite()) {
                    all = false;
                    break;
                }
                let p = self.scene.spec.pos_f[i];
                let (qx, qy) = (s.x - cx, s.y - cy);
                cross += p.x * qy - p.y * qx;
                dot += p.x * qx + p.y * qy;
            }
            if !all || (cross == 0.0 && dot == 0.0) {
                out.push(f64::NAN);
                continue;
            }
            let mut h = cross.atan2(dot).to_degrees();
            if let Some(p) = prev {
                h = near(h, p);
            }
            prev = Some(h);
            out.push(h);
        }
        out
    }

    /// |e_ij − e_ij,d| of every designed edge per time [m], with the edge.
    pub fn range_errors(&self) -> Vec<((usize, usize), Vec<f64>)> {
        let spec = &self.scene.spec;
        spec.edges()
            .filter(|&(i, j)| i < self.n() && j < self.n())
            .map(|(i, j)| {
                let ed = spec.desired_range(i, j);
                let e: Vec<f64> = (0..self.series.t.len())
                    .map(|k| {
                        let (a, b) = (self.series.samples[i][k], self.series.samples[j][k]);
                        ((b.x - a.x).hypot(b.y - a.y) - ed).abs()
                    })
                    .collect();
                ((i, j), e)
            })
            .collect()
    }
}

fn darker(c: RGBColor) -> RGBColor {
    RGBColor(c.0 / 2, c.1 / 2, c.2 / 2)
}

/// `angle` shifted by a multiple of 360° to lie within 180° of `reference`.
pub fn near(angle: f64, reference: f64) -> f64 {
    if !(angle.is_finite() && reference.is_finite()) {
        return angle;
    }
    angle - 360.0 * ((angle - reference) / 360.0).round()
}

fn title_area<'a>(
    root: &Area<'a>,
    title: &str,
    subtitle: &str,
) -> Result<Area<'a>, canvas::DrawError> {
    let (top, body) = root.split_vertically(56);
    top.draw(&Text::new(title.to_string(), (14, 8), font(20.0)))?;
    top.draw(&Text::new(
        subtitle.to_string(),
        (14, 33),
        font(14.0).color(&RGBColor(90, 90, 90)),
    ))?;
    Ok(body)
}

const LEGEND_W: u32 = 230;
const Y_LABEL_W: u32 = 70;
const X_LABEL_H: u32 = 50;
const MARGIN: u32 = 12;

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

/// A labelled line of a time-series panel: (label, mark, points).
type TsLine = (String, Mark, Vec<(f64, f64)>);

/// One time-series panel: lines on t.
struct Panel {
    y_desc: String,
    lines: Vec<TsLine>,
    /// Horizontal reference lines (label, y).
    hlines: Vec<(String, f64)>,
    /// Break lines where y jumps by more than this (wrapped angles).
    jump: f64,
    /// Start the y axis at zero (errors).
    from_zero: bool,
}

impl Panel {
    fn is_empty(&self) -> bool {
        !self
            .lines
            .iter()
            .any(|l| l.2.iter().any(|p| p.0.is_finite() && p.1.is_finite()))
    }
}

/// Stacked time-series panels sharing the t axis, each with its own legend strip.
struct TimePanels {
    title: String,
    subtitle: String,
    panels: Vec<Panel>,
    t: (f64, f64),
}

const PANEL_H: u32 = 340;
const TS_W: u32 = 1100;

impl Figure for TimePanels {
    fn size(&self) -> (u32, u32) {
        (TS_W, 56 + PANEL_H * self.panels.len() as u32)
    }

    fn draw(&self, root: &Area) -> DrawResult {
        let body = title_area(root, &self.title, &self.subtitle)?;
        let rows = body.split_evenly((self.panels.len(), 1));
        for (p, area) in self.panels.iter().zip(rows) {
            let (left, right) = area.split_horizontally(TS_W - LEGEND_W);
            let ys = p
                .lines
                .iter()
                .flat_map(|l| l.2.iter().map(|q| q.1))
                .chain(p.hlines.iter().map(|h| h.1));
            let (mut y0, y1) = padded_range(ys, 0.05);
            if p.from_zero && y0 > 0.0 && y0 < 0.2 * y1 {
                y0 = 0.0;
            }
            let mut chart = ChartBuilder::on(&left)
                .margin(MARGIN)
                .x_label_area_size(X_LABEL_H)
                .y_label_area_size(Y_LABEL_W)
                .build_cartesian_2d(self.t.0..self.t.1, y0..y1)?;
            chart
                .configure_mesh()
                .x_desc("t [s]")
                .y_desc(p.y_desc.clone())
                .label_style(font(14.0))
                .axis_desc_style(font(15.0))
                .max_light_lines(2)
                .light_line_style(RGBColor(242, 242, 242))
                .draw()?;
            for (label, y) in &p.hlines {
                chart.draw_series(DashedLineSeries::new(
                    vec![(self.t.0, *y), (self.t.1, *y)],
                    8,
                    6,
                    BLACK.stroke_width(1),
                ))?;
                chart.draw_series(std::iter::once(Text::new(
                    label.clone(),
                    (self.t.0 + 0.01 * (self.t.1 - self.t.0), *y),
                    font(12.0),
                )))?;
            }
            for (_, mark, pts) in &p.lines {
                for run in finite_runs(pts, p.jump) {
                    match *mark {
                        Mark::Dashed(c, w) => {
                            chart.draw_series(DashedLineSeries::new(
                                run,
                                6,
                                4,
                                c.stroke_width(w),
                            ))?;
                        }
                        Mark::Line(c, w) => {
                            chart.draw_series(LineSeries::new(run, c.stroke_width(w)))?;
                        }
                        _ => {}
                    }
                }
            }
            let entries: Vec<(String, Mark)> = p
                .lines
                .iter()
                .filter(|l| !l.0.is_empty())
                .map(|l| (l.0.clone(), l.1))
                .collect();
            canvas::legend(&right, "", &entries)?;
        }
        Ok(())
    }
}

fn t_range(d: &RunData) -> (f64, f64) {
    let t = &d.series.t;
    match (t.first(), t.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        (Some(&a), _) => (a, a + 1.0),
        _ => (0.0, 1.0),
    }
}

fn save_panels(
    d: &RunData,
    title: &str,
    panels: Vec<Panel>,
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let panels: Vec<Panel> = panels.into_iter().filter(|p| !p.is_empty()).collect();
    if panels.is_empty() {
        return Ok(None);
    }
    let fig = TimePanels {
        title: title.into(),
        subtitle: d.label(),
        panels,
        t: t_range(d),
    };
    canvas::save(&fig, out, name).map(Some)
}

/// Writes the range errors of every designed pair and the recorded instantaneous M1 (Fig
/// 7.14 / 7.15 / 7.18a analogue); `None` when the run has no designed edge.
pub fn range_errors(
    d: &RunData,
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let t = &d.series.t;
    let mut lines: Vec<TsLine> = d
        .range_errors()
        .into_iter()
        .enumerate()
        .map(|(k, ((i, j), e))| {
            (
                format!("pair {i}–{j}"),
                Mark::Line(colour(k), 2),
                t.iter().copied().zip(e).collect(),
            )
        })
        .collect();
    if lines.is_empty() {
        return Ok(None);
    }
    if let Some(s0) = d.series.samples.first() {
        lines.push((
            "M1 (max over pairs)".into(),
            Mark::Dashed(BLACK, 2),
            t.iter().copied().zip(s0.iter().map(|s| s.m1)).collect(),
        ));
    }
    let panel = Panel {
        y_desc: "|e_ij − e_ij,d| [m]".into(),
        lines,
        hlines: Vec::new(),
        jump: f64::INFINITY,
        from_zero: true,
    };
    save_panels(
        d,
        "Horizontal range errors of the designed pairs (cf. thesis Fig 7.14 / 7.15 / 7.18a)",
        vec![panel],
        out,
        name,
    )
}

/// Writes the bearings of each UAV's aperture pair and its aperture vs the desired one (Fig
/// 7.16 analogue); `None` when the run recorded neither (no aperture control).
pub fn bearings(
    d: &RunData,
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let t = &d.series.t;
    let mut b = Panel {
        y_desc: "bearing in L_i [deg]".into(),
        lines: Vec::new(),
        hlines: Vec::new(),
        jump: 180.0,
        from_zero: false,
    };
    if let Some(h) = d.scene.hfov_deg {
        b.hlines.push((format!("FOV +{:.0}°", h / 2.0), h / 2.0));
        b.hlines.push((format!("FOV −{:.0}°", h / 2.0), -h / 2.0));
    }
    let mut a = Panel {
        y_desc: "aperture α_kij [deg]".into(),
        lines: Vec::new(),
        hlines: Vec::new(),
        jump: 180.0,
        from_zero: false,
    };
    let mut desired = Vec::new();
    for (i, s) in d.series.samples.iter().enumerate() {
        let c = colour(i);
        let pts = |f: fn(&super::data::Sample) -> f64| -> Vec<(f64, f64)> {
            t.iter().copied().zip(s.iter().map(f)).collect()
        };
        b.lines.push((
            format!("UAV {i}: β_ij (j)"),
            Mark::Line(c, 1),
            pts(|s| s.bearing_j),
        ));
        b.lines.push((
            format!("UAV {i}: β_ik (k)"),
            Mark::Dashed(c, 1),
            pts(|s| s.bearing_k),
        ));
        a.lines.push((
            format!("UAV {i}: α_kij"),
            Mark::Line(c, 1),
            pts(|s| s.aperture),
        ));
        desired.push((
            format!("UAV {i}: α_kij,d"),
            Mark::Dashed(darker(c), 3),
            pts(|s| s.aperture_des),
        ));
    }
    // Desired apertures on top of the (noisy) measured ones.
    a.lines.extend(desired);
    if b.is_empty() && a.is_empty() {
        return Ok(None);
    }
    save_panels(
        d,
        "Bearings of each UAV's aperture pair (j, k) and inter-edge apertures (cf. thesis Fig 7.16)",
        vec![b, a],
        out,
        name,
    )
}

/// Writes the external system's centre and heading estimates and every UAV's formation-heading
/// estimate against the truth (Fig 7.18b,c analogue); `None` when none was recorded
/// (leader-follower runs).
pub fn estimates(
    d: &RunData,
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let t = &d.series.t;
    let truth = d.true_heading_deg();
    let first = d.series.samples.first();
    let ext = |f: fn(&super::data::Sample) -> f64| -> Vec<f64> {
        first.map_or_else(Vec::new, |s| s.iter().map(f).collect())
    };
    let any = d
        .series
        .samples
        .iter()
        .flatten()
        .any(|s| s.est_fx.is_finite() || s.ext_cx.is_finite() || s.ext_heading.is_finite());
    if !any {
        return Ok(None);
    }
    let mut h = Panel {
        y_desc: "formation heading I_Fx [deg]".into(),
        lines: vec![(
            "truth".into(),
            Mark::Line(BLACK, 3),
            t.iter().copied().zip(truth.iter().copied()).collect(),
        )],
        hlines: Vec::new(),
        jump: 180.0,
        from_zero: false,
    };
    let ext_h = ext(|s| s.ext_heading);
    h.lines.push((
        "external system".into(),
        Mark::Dashed(RGBColor(214, 39, 40), 2),
        t.iter()
            .zip(&ext_h)
            .zip(&truth)
            .map(|((&t, &e), &r)| (t, near(e, r)))
            .collect(),
    ));
    for (i, s) in d.series.samples.iter().enumerate() {
        h.lines.push((
            format!("UAV {i} estimate"),
            Mark::Line(colour(i), 1),
            t.iter()
                .zip(s)
                .zip(&truth)
                .map(|((&t, s), &r)| (t, near(s.est_fx, r)))
                .collect(),
        ));
    }
    // Errors: estimate − truth, wrapped to ±180°.
    let mut he = Panel {
        y_desc: "heading estimate − truth [deg]".into(),
        lines: Vec::new(),
        hlines: Vec::new(),
        jump: 180.0,
        from_zero: false,
    };
    let wrap = |e: f64, r: f64| near(e, r) - r;
    he.lines.push((
        "external system".into(),
        Mark::Dashed(RGBColor(214, 39, 40), 2),
        t.iter()
            .zip(&ext_h)
            .zip(&truth)
            .map(|((&t, &e), &r)| (t, wrap(e, r)))
            .collect(),
    ));
    for (i, s) in d.series.samples.iter().enumerate() {
        he.lines.push((
            format!("UAV {i} estimate"),
            Mark::Line(colour(i), 1),
            t.iter()
                .zip(s)
                .zip(&truth)
                .map(|((&t, s), &r)| (t, wrap(s.est_fx, r)))
                .collect(),
        ));
    }
    let centre = d.centre();
    let ce = Panel {
        y_desc: "centre estimate error [m]".into(),
        lines: vec![(
            "external: ‖ĉ − c‖".into(),
            Mark::Line(BLACK, 2),
            t.iter()
                .zip(ext(|s| s.ext_cx).iter().zip(ext(|s| s.ext_cy)))
                .zip(&centre)
                .map(|((&t, (&ex, ey)), &(cx, cy))| (t, (ex - cx).hypot(ey - cy)))
                .collect(),
        )],
        hlines: Vec::new(),
        jump: f64::INFINITY,
        from_zero: true,
    };
    let c = Panel {
        y_desc: "formation centre [m]".into(),
        lines: vec![
            (
                "x truth".into(),
                Mark::Line(colour(0), 3),
                t.iter().copied().zip(centre.iter().map(|c| c.0)).collect(),
            ),
            (
                "x external".into(),
                Mark::Dashed(RGBColor(0, 40, 100), 2),
                t.iter().copied().zip(ext(|s| s.ext_cx)).collect(),
            ),
            (
                "y truth".into(),
                Mark::Line(colour(1), 3),
                t.iter().copied().zip(centre.iter().map(|c| c.1)).collect(),
            ),
            (
                "y external".into(),
                Mark::Dashed(RGBColor(140, 60, 0), 2),
                t.iter().copied().zip(ext(|s| s.ext_cy)).collect(),
            ),
        ],
        hlines: Vec::new(),
        jump: f64::INFINITY,
        from_zero: false,
    };
    save_panels(
        d,
        "Formation heading and centre: estimates vs truth (cf. thesis Fig 7.18b,c)",
        vec![h, he, c, ce],
        out,
        name,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_are_moved_near_the_reference() {
        assert!((near(179.0, -179.0) - (-181.0)).abs() < 1e-9);
        assert!((near(10.0, 725.0) - 730.0).abs() < 1e-9);
        assert_eq!(snapshot_indices(10, 5), vec![0, 2, 5, 7, 9]);
    }
}
