//! Sweep-level figures, the panels of thesis Fig 7.20 (§7.2.4):
//! - [`m1_vs`]: M1 mean ± std (the instantaneous M1 pooled over time and the ok runs, as
//!   `aggregate::pool` does for the report's table) against `n_uav` or `psi_b_deg`, one line per
//!   steering mode (and per value of the other axis when it has few values), error bars ±1 std
//!   (Fig 7.20a,b);
//! - [`segment_bars`]: per course segment and steering mode, the mean over ok runs of the
//!   segment's time-mean M1 as a bar, ±1 std across runs (the `segments` table holds no
//!   per-segment sample std, so the spread is between runs), the mean segment maximum as a
//!   diamond (Fig 7.20c);
//! - [`m2_bars`]: M2 per steering mode with its Wilson 95 % interval (the M2 values quoted with
//!   Fig 7.20c), over every run with a row: a diverged or panicked run is a failure of integrity,
//!   as in the tables ([`M2Counts`]); on Scenario 2 runs the thesis's M2 (L10534) is a diamond.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use plotters::prelude::*;

use super::canvas::{
    self, Area, DrawResult, Figure, Mark, colour, font, padded_range, steering_colour,
};
use super::data::RunInfo;
use crate::AnalysisError;
use crate::aggregate::{M2Counts, Z95, pool, wilson};
use crate::load::{SegmentRow, Value};

/// The sweep axis of an M1 panel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Formation size `n_uav`.
    NUav,
    /// Yaw bias ψ_b \[deg\], `psi_b_deg`.
    PsiB,
}

impl Axis {
    fn of(self, r: &RunInfo) -> f64 {
        match self {
            Axis::NUav => r.n_uav as f64,
            Axis::PsiB => r.psi_b_deg,
        }
    }

    fn other(self) -> Axis {
        match self {
            Axis::NUav => Axis::PsiB,
            Axis::PsiB => Axis::NUav,
        }
    }

    fn desc(self) -> &'static str {
        match self {
            Axis::NUav => "formation size N [UAVs]",
            Axis::PsiB => "yaw bias ψ_b [deg]",
        }
    }

    fn short(self, v: f64) -> String {
        match self {
            Axis::NUav => format!("N = {v}"),
            Axis::PsiB => format!("ψ_b = {v}°"),
        }
    }
}

/// The runs whose M1 counts: status `ok` with samples.
pub fn formation_runs(runs: &[RunInfo]) -> Vec<&RunInfo> {
    runs.iter()
        .filter(|r| r.status == "ok" && r.m1_samples > 0 && r.m1_mean_m.is_finite())
        .collect()
}

/// Distinct values of an axis among `runs`, sorted.
pub fn distinct(runs: &[&RunInfo], axis: Axis) -> Vec<f64> {
    let mut v: Vec<Value> = runs.iter().map(|r| Value::Float(axis.of(r))).collect();
    v.sort();
    v.dedup();
    v.into_iter()
        .filter_map(|x| match x {
            Value::Float(f) => Some(f),
            _ => None,
        })
        .collect()
}

/// One line of an M1 panel: label, colour, dashed, points (x, mean, std, runs).
pub(super) type Line = (String, RGBColor, bool, Vec<(f64, f64, f64, usize)>);

pub(super) struct XyErr {
    pub(super) title: String,
    pub(super) subtitle: String,
    pub(super) x_desc: String,
    pub(super) y_desc: String,
    pub(super) lines: Vec<Line>,
    /// Category names for a categorical x axis (positions 0, 1, …).
    pub(super) categories: Vec<String>,
    /// Bars instead of lines: (x, height, lo, hi, colour, marker) with an optional diamond.
    pub(super) bars: Vec<Bar>,
    pub(super) bar_w: f64,
    pub(super) legend: Vec<(String, Mark)>,
    pub(super) y_from_zero: bool,
    /// Label only the integers of the x axis (N, categories).
    pub(super) x_integer: bool,
    /// The axis values of a numeric x axis (the lines' points are offset a little).
    pub(super) x_values: Vec<f64>,
}

#[derive(Clone, Debug)]
pub(super) struct Bar {
    pub(super) x: f64,
    pub(super) h: f64,
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) colour: RGBColor,
    pub(super) diamond: Option<f64>,
    pub(super) label: String,
}

const W: u32 = 1000;
const H: u32 = 560;
const LEGEND_W: u32 = 250;

impl Figure for XyErr {
    fn size(&self) -> (u32, u32) {
        (W, H)
    }

    fn draw(&self, root: &Area) -> DrawResult {
        let (top, body) = root.split_vertically(56);
        top.draw(&Text::new(self.title.clone(), (14, 8), font(20.0)))?;
        top.draw(&Text::new(
            self.subtitle.clone(),
            (14, 33),
            font(14.0).color(&RGBColor(90, 90, 90)),
        ))?;
        let (left, right) = body.split_horizontally(W - LEGEND_W);
        let (x0, x1) = if self.categories.is_empty() {
            // A third of the smallest step beyond the extreme values.
            let xs = &self.x_values;
            let mut v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
            v.sort_by(f64::total_cmp);
            let step = v
                .windows(2)
                .map(|w| w[1] - w[0])
                .filter(|d| *d > 1e-6)
                .fold(f64::INFINITY, f64::min);
            match (v.first(), v.last()) {
                (Some(&a), Some(&b)) if step.is_finite() => (a - step / 3.0, b + step / 3.0),
                _ => padded_range(xs.iter().copied(), 0.08),
            }
        } else {
            (-0.6, self.categories.len() as f64 - 0.4)
        };
        let ys = self
            .lines
            .iter()
            .flat_map(|l| l.3.iter().flat_map(|p| [p.1 - p.2, p.1 + p.2]))
            .chain(
                self.bars
                    .iter()
                    .flat_map(|b| [b.lo, b.hi, b.h, b.diamond.unwrap_or(f64::NAN)]),
            );
        let (mut y0, mut y1) = padded_range(ys, 0.08);
        if self.y_from_zero {
            y0 = 0.0;
            y1 = y1.max(1e-3);
        }
        let cats = self.categories.clone();
        let integer = self.x_integer || !cats.is_empty();
        let fmt = move |v: &f64| -> String {
            let on_int = (v - v.round()).abs() < 1e-6;
            if !cats.is_empty() {
                if on_int && v.round() >= 0.0 {
                    cats.get(v.round() as usize).cloned().unwrap_or_default()
                } else {
                    String::new()
                }
            } else if integer {
                if on_int {
                    format!("{}", v.round() as i64)
                } else {
                    String::new()
                }
            } else {
                let t = format!("{v:.2}");
                t.trim_end_matches('0').trim_end_matches('.').to_string()
            }
        };
        let mut chart = ChartBuilder::on(&left)
            .margin(12)
            .x_label_area_size(50)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)?;
        let mut mesh = chart.configure_mesh();
        // At most two ticks per unit, so every integer gets one: see the formatter.
        if !self.categories.is_empty() {
            mesh.x_labels(2 * self.categories.len() + 1);
        } else if integer {
            mesh.x_labels(2 * (x1 - x0).ceil() as usize + 2);
        }
        if !self.categories.is_empty() {
            mesh.disable_x_mesh();
        }
        mesh.x_desc(self.x_desc.clone())
            .y_desc(self.y_desc.clone())
            .x_label_formatter(&fmt)
            .label_style(font(14.0))
            .axis_desc_style(font(15.0))
            .max_light_lines(2)
            .light_line_style(RGBColor(242, 242, 242))
            .draw()?;
        let cap = 0.012 * (x1 - x0);
        let errbar = |x: f64, lo: f64, hi: f64, c: RGBColor| {
            vec![
                PathElement::new(vec![(x, lo), (x, hi)], c.stroke_width(2)),
                PathElement::new(vec![(x - cap, lo), (x + cap, lo)], c.stroke_width(2)),
                PathElement::new(vec![(x - cap, hi), (x + cap, hi)], c.stroke_width(2)),
            ]
        };
        for (_, c, dashed, pts) in &self.lines {
            let xy: Vec<(f64, f64)> = pts.iter().map(|p| (p.0, p.1)).collect();
            if *dashed {
                chart.draw_series(DashedLineSeries::new(xy, 8, 5, c.stroke_width(2)))?;
            } else {
                chart.draw_series(LineSeries::new(xy, c.stroke_width(2)))?;
            }
            for &(x, m, s, _) in pts {
                if s.is_finite() {
                    chart.draw_series(errbar(x, (m - s).max(y0), m + s, *c))?;
                }
                chart.draw_series(std::iter::once(Circle::new((x, m), 4, c.filled())))?;
            }
        }
        for b in &self.bars {
            let hw = 0.5 * self.bar_w;
            chart.draw_series(std::iter::once(Rectangle::new(
                [(b.x - hw, y0.max(0.0)), (b.x + hw, b.h)],
                b.colour.mix(0.75).filled(),
            )))?;
            if b.lo.is_finite() && b.hi.is_finite() {
                chart.draw_series(errbar(b.x, b.lo.max(y0), b.hi, BLACK))?;
            }
            if let Some(dm) = b.diamond.filter(|v| v.is_finite()) {
                let (dx, dy) = (0.25 * hw, 0.02 * (y1 - y0));
                chart.draw_series(std::iter::once(Polygon::new(
                    vec![
                        (b.x, dm + dy),
                        (b.x + dx, dm),
                        (b.x, dm - dy),
                        (b.x - dx, dm),
                    ],
                    BLACK.filled(),
                )))?;
            }
            if !b.label.is_empty() {
                chart.draw_series(std::iter::once(Text::new(
                    b.label.clone(),
                    (b.x - 0.8 * hw, y0 + 0.03 * (y1 - y0)),
                    font(12.0),
                )))?;
            }
        }
        canvas::legend(&right, "", &self.legend)
    }
}

fn mode_label(m: &str) -> String {
    m.replace('_', "-")
}

fn subtitle(runs: &[&RunInfo]) -> String {
    subtitle_of(runs, "ok runs")
}

/// "`n` `what`; scenario …".
fn subtitle_of(runs: &[&RunInfo], what: &str) -> String {
    let mut sc: Vec<&str> = runs.iter().map(|r| r.scenario.as_str()).collect();
    sc.sort_unstable();
    sc.dedup();
    format!("{} {what}; scenario {}", runs.len(), sc.join(", "))
}

/// Writes M1 mean ± std against `axis` (Fig 7.20a,b analogue); `None` when the axis has fewer
/// than two values among the ok runs.
pub fn m1_vs(
    runs: &[RunInfo],
    axis: Axis,
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let ok = formation_runs(runs);
    let xs = distinct(&ok, axis);
    if xs.len() < 2 {
        return Ok(None);
    }
    let others = distinct(&ok, axis.other());
    let split = others.len() > 1 && others.len() <= 4;
    // (mode, other value or NaN) → x → parts
    type Parts = Vec<(i64, f64, f64)>;
    let mut groups: BTreeMap<(String, Value), BTreeMap<Value, Parts>> = BTreeMap::new();
    for r in &ok {
        let o = if split {
            Value::Float(axis.other().of(r))
        } else {
            Value::Null
        };
        groups
            .entry((r.steering.clone(), o))
            .or_default()
            .entry(Value::Float(axis.of(r)))
            .or_default()
            .push((r.m1_samples, r.m1_mean_m, r.m1_std_m));
    }
    let n_groups = groups.len();
    let step = xs
        .windows(2)
        .map(|w| w[1] - w[0])
        .fold(f64::INFINITY, f64::min);
    let mut lines = Vec::new();
    let mut legend = Vec::new();
    for (g, ((mode, other), cells)) in groups.into_iter().enumerate() {
        // A small horizontal offset per line keeps the error bars apart.
        let off = if n_groups > 1 {
            0.12 * step * (g as f64 - 0.5 * (n_groups - 1) as f64) / n_groups as f64
        } else {
            0.0
        };
        let pts: Vec<(f64, f64, f64, usize)> = cells
            .into_iter()
            .filter_map(|(x, parts)| {
                let Value::Float(x) = x else { return None };
                let (m, s, _) = pool(&parts);
                Some((x + off, m, s, parts.len()))
            })
            .collect();
        let (c, dashed, label) = match other {
            Value::Float(o) => {
                let k = others.iter().position(|&v| v == o).unwrap_or(0);
                (
                    colour(k),
                    mode == "leader_follower",
                    format!("{}, {}", mode_label(&mode), axis.other().short(o)),
                )
            }
            _ => (steering_colour(&mode), false, mode_label(&mode)),
        };
        legend.push((
            label.clone(),
            if dashed {
                Mark::Dashed(c, 2)
            } else {
                Mark::Line(c, 2)
            },
        ));
        lines.push((label, c, dashed, pts));
    }
    legend.push(("error bars: ±1 std".into(), Mark::Text));
    let fig = XyErr {
        title: format!(
            "M1 mean ± std vs {} (cf. thesis Fig 7.20a,b)",
            match axis {
                Axis::NUav => "formation size",
                Axis::PsiB => "yaw bias ψ_b",
            }
        ),
        subtitle: format!(
            "{}; instantaneous M1 pooled over time and runs{}",
            subtitle(&ok),
            if split {
                ""
            } else {
                " (and over the other axis)"
            }
        ),
        x_desc: axis.desc().into(),
        y_desc: "M1 [m]".into(),
        lines,
        categories: Vec::new(),
        bars: Vec::new(),
        bar_w: 0.0,
        legend,
        y_from_zero: true,
        x_integer: axis == Axis::NUav,
        x_values: xs,
    };
    canvas::save(&fig, out, name).map(Some)
}

/// Distinct steering modes among `runs`, in a fixed order (LF before VS).
fn modes(runs: &[&RunInfo]) -> Vec<String> {
    let mut m: Vec<String> = runs.iter().map(|r| r.steering.clone()).collect();
    m.sort();
    m.dedup();
    m
}

/// Writes the per-segment M1 bars by steering mode (Fig 7.20c analogue); `None` without
/// segment rows for ok runs.
pub fn segment_bars(
    runs: &[RunInfo],
    segments: &[SegmentRow],
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let ok = formation_runs(runs);
    let by_id: BTreeMap<&str, &RunInfo> = ok.iter().map(|r| (r.run_id.as_str(), *r)).collect();
    let rows: Vec<(&SegmentRow, &RunInfo)> = segments
        .iter()
        .filter_map(|s| by_id.get(s.run_id.as_str()).map(|r| (s, *r)))
        .filter(|(s, _)| s.m1_mean_m.is_finite())
        .collect();
    if rows.is_empty() {
        return Ok(None);
    }
    // Segments in course order: by their median entry time.
    let mut enter: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    for (s, _) in &rows {
        enter.entry(&s.segment).or_default().push(s.t_enter_s);
    }
    let mut order: Vec<(&str, f64)> = enter
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(f64::total_cmp);
            (k, v[v.len() / 2])
        })
        .collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(b.0)));
    let cats: Vec<String> = order.iter().map(|o| o.0.to_string()).collect();
    let mut run_refs: Vec<&RunInfo> = rows.iter().map(|r| r.1).collect();
    run_refs.sort_by(|a, b| a.run_id.cmp(&b.run_id));
    run_refs.dedup_by(|a, b| a.run_id == b.run_id);
    let ms = modes(&run_refs);
    let bar_w = 0.8 / ms.len() as f64;
    let mut bars = Vec::new();
    for (ci, cat) in cats.iter().enumerate() {
        for (mi, m) in ms.iter().enumerate() {
            let v: Vec<&SegmentRow> = rows
                .iter()
                .filter(|(s, r)| &s.segment == cat && &r.steering == m)
                .map(|(s, _)| *s)
                .collect();
            if v.is_empty() {
                continue;
            }
            let n = v.len() as f64;
            let mean = v.iter().map(|s| s.m1_mean_m).sum::<f64>() / n;
            let std = if v.len() > 1 {
                (v.iter().map(|s| (s.m1_mean_m - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                f64::NAN
            };
            let maxes: Vec<f64> = v
                .iter()
                .map(|s| s.m1_max_m)
                .filter(|x| x.is_finite())
                .collect();
            let diamond =
                (!maxes.is_empty()).then(|| maxes.iter().sum::<f64>() / maxes.len() as f64);
            bars.push(Bar {
                x: ci as f64 + (mi as f64 - 0.5 * (ms.len() - 1) as f64) * bar_w,
                h: mean,
                lo: mean - std,
                hi: mean + std,
                colour: steering_colour(m),
                diamond,
                label: format!("n={}", v.len()),
            });
        }
    }
    let mut legend: Vec<(String, Mark)> = ms
        .iter()
        .map(|m| (mode_label(m), Mark::Patch(steering_colour(m))))
        .collect();
    legend.push(("bar: mean of segment M1 means".into(), Mark::Text));
    legend.push(("error bar: ±1 std across runs".into(), Mark::Line(BLACK, 2)));
    legend.push(("◆ mean of segment M1 maxima".into(), Mark::Text));
    let fig = XyErr {
        title: "M1 per course segment and steering mode (cf. thesis Fig 7.20c)".into(),
        subtitle: format!("{}; n = runs per bar", subtitle(&run_refs)),
        x_desc: "course segment".into(),
        y_desc: "M1 [m]".into(),
        lines: Vec::new(),
        categories: cats,
        bars,
        bar_w,
        legend,
        y_from_zero: true,
        x_integer: true,
        x_values: Vec::new(),
    };
    canvas::save(&fig, out, name).map(Some)
}

/// The runs M2 counts: every run with a row in a formation study — the formation runs (ok, with
/// M1 samples) and every run that diverged or panicked (a failure of integrity). Ok runs
/// without M1 samples (sensor characterisations) are no formation runs.
pub fn m2_runs(runs: &[RunInfo]) -> Vec<&RunInfo> {
    let formation = |r: &RunInfo| r.m1_samples > 0 && r.m1_mean_m.is_finite();
    runs.iter()
        .filter(|r| r.status != "ok" || formation(r))
        .collect()
}

/// M2 per steering mode over [`m2_runs`], counted as the tables count it
/// ([`M2Counts::of_status`]).
pub fn m2_by_mode(runs: &[RunInfo]) -> Vec<(String, M2Counts)> {
    let counted = m2_runs(runs);
    modes(&counted)
        .into_iter()
        .map(|m| {
            let c = M2Counts::of_status(
                counted
                    .iter()
                    .filter(|r| r.steering == m)
                    .map(|r| (r.status.as_str(), r.m2_fail)),
            );
            (m, c)
        })
        .collect()
}

/// Writes M2 per steering mode with Wilson 95 % intervals, over every run with a row
/// ([`m2_by_mode`]); `None` without such runs.
pub fn m2_bars(
    runs: &[RunInfo],
    out: &Path,
    name: &str,
) -> Result<Option<Vec<PathBuf>>, AnalysisError> {
    let by_mode = m2_by_mode(runs);
    if by_mode.is_empty() {
        return Ok(None);
    }
    let ms: Vec<String> = by_mode.iter().map(|(m, _)| m.clone()).collect();
    let scenario2 = m2_runs(runs)
        .iter()
        .all(|r| r.scenario == crate::thesis::SCENARIO2);
    let mut bars = Vec::new();
    for (i, (m, c)) in by_mode.iter().enumerate() {
        let (k, n) = (c.failures(), c.runs);
        let (lo, hi) = wilson(k, n, Z95);
        bars.push(Bar {
            x: i as f64,
            h: 100.0 * k as f64 / n as f64,
            lo: 100.0 * lo,
            hi: 100.0 * hi,
            colour: steering_colour(m),
            diamond: scenario2.then(|| thesis_m2_pct(m)).flatten(),
            label: format!("{} runs", c.describe()),
        });
    }
    let mut legend: Vec<(String, Mark)> = ms
        .iter()
        .map(|m| (mode_label(m), Mark::Patch(steering_colour(m))))
        .collect();
    if scenario2 {
        legend.push((
            "diamond: the thesis's M2 (L10534: VS 25 %, LF 41.5 %, ≈ 10 runs)".into(),
            Mark::Text,
        ));
    }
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
        title: "M2 per steering mode (cf. thesis §7.2.4, with Fig 7.20c)".into(),
        subtitle: subtitle_of(&m2_runs(runs), "runs with a row"),
        x_desc: "steering mode".into(),
        y_desc: "M2 [% of runs with a row]".into(),
        lines: Vec::new(),
        categories: ms.iter().map(|m| mode_label(m)).collect(),
        bars,
        bar_w: 0.5,
        legend,
        y_from_zero: true,
        x_integer: true,
        x_values: Vec::new(),
    };
    canvas::save(&fig, out, name).map(Some)
}

/// The thesis's Scenario 2 M2 of a steering mode, in % (L10534), for the plot's markers.
fn thesis_m2_pct(mode: &str) -> Option<f64> {
    match mode {
        "virtual_structure" => Some(25.0),
        "leader_follower" => Some(41.5),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(id: &str, mode: &str, status: &str, samples: i64, m2_fail: bool) -> RunInfo {
        RunInfo {
            run_id: id.into(),
            scenario: "s724_scenario2".into(),
            seed: 0,
            n_uav: 4,
            psi_b_deg: 10.0,
            steering: mode.into(),
            course: "cluttered".into(),
            status: status.into(),
            m1_mean_m: if samples > 0 { 0.2 } else { f64::NAN },
            m1_std_m: 0.1,
            m1_samples: samples,
            m1_max_m: 0.5,
            m2_fail,
            config_toml: String::new(),
        }
    }

    #[test]
    fn m2_bars_count_diverged_and_panicked_runs_as_failures_like_the_tables() {
        let runs = vec![
            run("a", "leader_follower", "ok", 100, true),
            run("b", "leader_follower", "ok", 100, false),
            run("c", "leader_follower", "diverged", 40, false),
            run("d", "leader_follower", "panicked", 0, false),
            run("e", "virtual_structure", "ok", 100, false),
            run("f", "virtual_structure", "ok", 100, false),
        ];
        let by_mode = m2_by_mode(&runs);
        let lf = M2Counts {
            runs: 4,
            broke: 1,
            diverged: 1,
            panicked: 1,
        };
        assert_eq!(by_mode[0], ("leader_follower".to_string(), lf));
        assert_eq!(by_mode[0].1.failures(), 3);
        assert_eq!(by_mode[1].1.runs, 2);
        assert_eq!(by_mode[1].1.failures(), 0);
        // The same counts as the tables' rule over the same (status, M2) pairs.
        let lf_runs = runs.iter().filter(|r| r.steering == "leader_follower");
        assert_eq!(
            M2Counts::of_status(lf_runs.map(|r| (r.status.as_str(), r.m2_fail))),
            lf
        );
        // Ok runs without M1 samples (a sensor characterisation) are no formation runs.
        assert!(m2_by_mode(&[run("g", "leader_follower", "ok", 0, false)]).is_empty());
    }
}
