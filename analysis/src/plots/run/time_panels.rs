//! Time-series figures of one run, stacked panels on a shared t axis: the range errors of the
//! designed pairs with M1 (Fig 7.14 / 7.15 / 7.18a), the bearings and apertures of the aperture
//! pairs (Fig 7.16), and the external and on-board estimates against the truth (Fig 7.18b,c).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::super::canvas::{
    self, Area, DrawResult, Figure, Mark, colour, finite_runs, font, padded_range,
};
use super::super::data::Sample;
use super::{LEGEND_W, MARGIN, RunData, X_LABEL_H, Y_LABEL_W, darker, near, title_area};
use crate::AnalysisError;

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
        let pts = |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> {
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
    let ext = |f: fn(&Sample) -> f64| -> Vec<f64> {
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
