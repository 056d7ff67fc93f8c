//! The scalability study's figures ([`crate::scalability`]): M1 mean ± std vs N and M2 (with
//! Wilson 95 % intervals) vs N, one line or bar per (steering mode, sensor) — the Fig 7.20a,b
//! panel carried past the thesis's six UAVs. N is a categorical axis (6 … 500 would crowd the
//! small formations on a linear one).

use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::canvas::{self, Mark, steering_colour};
use super::sweep::{Bar, Line, XyErr};
use crate::AnalysisError;
use crate::scalability::{ScaleRun, cells, summarise};

/// (sensor, mode) pairs present, IR first; and the distinct N, ascending.
fn layout(runs: &[ScaleRun]) -> (Vec<(String, String)>, Vec<i64>) {
    let mut groups: Vec<(String, String)> = runs
        .iter()
        .map(|r| (r.sensor.clone(), r.steering.clone()))
        .collect();
    groups.sort_by(|a, b| (a.0 != "ir", &a.0, &a.1).cmp(&(b.0 != "ir", &b.0, &b.1)));
    groups.dedup();
    let mut ns: Vec<i64> = runs.iter().map(|r| r.n_uav).collect();
    ns.sort_unstable();
    ns.dedup();
    (groups, ns)
}

fn label(sensor: &str, mode: &str) -> String {
    format!("{}, {sensor}", mode.replace('_', "-"))
}

/// Dashed for the ideal sensor, solid for IR (and any other).
fn dashed(sensor: &str) -> bool {
    sensor == "ideal"
}

/// A light version of a mode's colour for the ideal sensor's bars.
fn bar_colour(sensor: &str, mode: &str) -> RGBColor {
    let c = steering_colour(mode);
    if dashed(sensor) {
        RGBColor(
            ((c.0 as u16 + 2 * 255) / 3) as u8,
            ((c.1 as u16 + 2 * 255) / 3) as u8,
            ((c.2 as u16 + 2 * 255) / 3) as u8,
        )
    } else {
        c
    }
}

fn subtitle(runs: &[ScaleRun]) -> String {
    let ok = runs.iter().filter(|r| r.status == "ok").count();
    format!(
        "{} runs ({ok} ok); Scenario 1, full script; N = 6: the thesis's arrowhead, N ≥ 12: hexagonal patch",
        runs.len()
    )
}

/// Writes M1 mean ± std vs N; `None` with fewer than two N.
pub fn m1_vs_n(
    runs: &[ScaleRun],
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let (groups, ns) = layout(runs);
    if ns.len() < 2 {
        return Ok(None);
    }
    let c = cells(runs);
    let k = groups.len();
    let mut lines: Vec<Line> = Vec::new();
    let mut legend = Vec::new();
    for (g, (sensor, mode)) in groups.iter().enumerate() {
        let off = 0.2 * (g as f64 - 0.5 * (k as f64 - 1.0)) / k.max(1) as f64;
        let pts: Vec<(f64, f64, f64, usize)> = ns
            .iter()
            .enumerate()
            .filter_map(|(i, n)| {
                let v = c.get(&(sensor.clone(), mode.clone(), *n))?;
                let s = summarise(v);
                s.m1.0
                    .is_finite()
                    .then_some((i as f64 + off, s.m1.0, s.m1.1, s.runs))
            })
            .collect();
        let col = steering_colour(mode);
        let l = label(sensor, mode);
        legend.push((
            l.clone(),
            if dashed(sensor) {
                Mark::Dashed(col, 2)
            } else {
                Mark::Line(col, 2)
            },
        ));
        lines.push((l, col, dashed(sensor), pts));
    }
    legend.push(("error bars: ±1 std".into(), Mark::Text));
    let fig = XyErr {
        title: "M1 mean ± std vs formation size (beyond Fig 7.20a,b)".into(),
        subtitle: subtitle(runs),
        x_desc: "formation size N".into(),
        y_desc: "M1 [m]".into(),
        lines,
        categories: ns.iter().map(|n| n.to_string()).collect(),
        bars: Vec::new(),
        bar_w: 0.0,
        legend,
        y_from_zero: true,
        x_integer: true,
        x_values: Vec::new(),
    };
    canvas::save(&fig, out, name).map(Some)
}

/// Writes M2 vs N with Wilson 95 % intervals; `None` with fewer than two N.
pub fn m2_vs_n(
    runs: &[ScaleRun],
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let (groups, ns) = layout(runs);
    if ns.len() < 2 {
        return Ok(None);
    }
    let c = cells(runs);
    let k = groups.len().max(1);
    let w = 0.8 / k as f64;
    let mut bars = Vec::new();
    for (i, n) in ns.iter().enumerate() {
        for (g, (sensor, mode)) in groups.iter().enumerate() {
            let Some(v) = c.get(&(sensor.clone(), mode.clone(), *n)) else {
                continue;
            };
            let p = summarise(v).m2_prop;
            bars.push(Bar {
                x: i as f64 + w * (g as f64 - 0.5 * (k as f64 - 1.0)),
                h: 100.0 * p.k as f64 / p.n.max(1) as f64,
                lo: 100.0 * p.ci.0,
                hi: 100.0 * p.ci.1,
                colour: bar_colour(sensor, mode),
                diamond: None,
                label: String::new(),
            });
        }
    }
    let mut legend: Vec<(String, Mark)> = groups
        .iter()
        .map(|(s, m)| (label(s, m), Mark::Patch(bar_colour(s, m))))
        .collect();
    legend.extend([
        (
            "bar: M2 = broke and not recovered, diverged or panicked".into(),
            Mark::Text,
        ),
        (
            "error bar: Wilson 95 % interval".into(),
            Mark::Line(BLACK, 2),
        ),
    ]);
    let fig = XyErr {
        title: "M2 vs formation size, Wilson 95 % intervals".into(),
        subtitle: subtitle(runs),
        x_desc: "formation size N".into(),
        y_desc: "M2 [% of runs]".into(),
        lines: Vec::new(),
        categories: ns.iter().map(|n| n.to_string()).collect(),
        bars,
        bar_w: 0.9 * w,
        legend,
        y_from_zero: true,
        x_integer: true,
        x_values: Vec::new(),
    };
    canvas::save(&fig, out, name).map(Some)
}
