//! The sections read from `runs` and `segments`: M1 and M2 per cell of the sweep, and M1 per
//! course segment (Fig 7.20c).

use std::path::Path;

use super::{Section, num, raw};
use crate::AnalysisError;
use crate::aggregate::{self, CellStats};
use crate::load::{self, SegmentRow};
use crate::schema::Table as DataTable;
use crate::tables::{Align, Table};

/// M1 and M2 per cell, from `runs`.
pub fn runs_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, DataTable::Runs)?.is_empty() {
        return Ok(None);
    }
    let runs = load::load_runs(dir)?;
    let stats = aggregate::by_cell(&runs);
    Ok(Some(cells_section(&runs, &stats)))
}

fn cells_section(runs: &load::Runs, stats: &[CellStats]) -> Section {
    let mut headers: Vec<String> = runs.swept.clone();
    let mut align = vec![Align::Right; headers.len()];
    for h in [
        "runs",
        "ok",
        "diverged",
        "panicked",
        "M1 mean ± std [m]",
        "M1 max mean [m]",
        "M2 [%]",
        "M2 95 % CI [%]",
    ] {
        headers.push(h.into());
        align.push(Align::Right);
    }
    let mut csv_headers: Vec<String> = runs.swept.clone();
    csv_headers.extend(
        [
            "runs",
            "ok",
            "diverged",
            "panicked",
            "m1_mean_m",
            "m1_std_m",
            "m1_samples",
            "m1_max_mean_m",
            "m2_pct",
            "m2_ci_low_pct",
            "m2_ci_high_pct",
        ]
        .map(String::from),
    );
    let mut rows = Vec::new();
    let mut csv_rows = Vec::new();
    for s in stats {
        let cell: Vec<String> = s.cell.iter().map(|v| v.to_string()).collect();
        let mut r = cell.clone();
        r.extend([
            s.runs.to_string(),
            s.ok.to_string(),
            s.diverged.to_string(),
            s.panicked.to_string(),
            format!("{} ± {}", num(s.m1_mean_m, 3), num(s.m1_std_m, 3)),
            num(s.m1_max_mean_m, 3),
            num(s.m2_pct, 1),
            format!("[{}, {}]", num(s.m2_ci_pct.0, 1), num(s.m2_ci_pct.1, 1)),
        ]);
        rows.push(r);
        let mut c = cell;
        c.extend([
            s.runs.to_string(),
            s.ok.to_string(),
            s.diverged.to_string(),
            s.panicked.to_string(),
            raw(s.m1_mean_m),
            raw(s.m1_std_m),
            s.m1_samples.to_string(),
            raw(s.m1_max_mean_m),
            raw(s.m2_pct),
            raw(s.m2_ci_pct.0),
            raw(s.m2_ci_pct.1),
        ]);
        csv_rows.push(c);
    }
    let total: u64 = stats.iter().map(|s| s.runs).sum();
    let ok: u64 = stats.iter().map(|s| s.ok).sum();
    let mut notes = vec![format!(
        "{total} runs in {} cells, {ok} ok; M1 pools every instantaneous sample of the ok \
             runs (a diverged or panicked run has no meaningful M1); M2 = broke and did not \
             recover, diverged or panicked, % of all runs (Wilson 95 % interval).",
        stats.len()
    )];
    notes.extend(runs.warnings.iter().cloned());
    Section {
        title: format!(
            "M1 and M2 per cell — sweep {}",
            if runs.sweeps.is_empty() {
                "-".to_string()
            } else {
                runs.sweeps.join(", ")
            }
        ),
        slug: "m1_m2_by_cell".into(),
        table: Table {
            headers,
            align,
            rows,
            csv_rows,
            csv_headers,
        },
        notes,
    }
}

/// M1 per course segment and cell, from `segments` (Fig 7.20c): per (cell, segment) the mean ±
/// std over runs of the segment's time-mean M1, the mean of its maxima, and the share of runs
/// whose formation broke inside it.
pub fn segments_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, DataTable::Segments)?.is_empty() {
        return Ok(None);
    }
    let segs = load::load_segments(dir)?;
    if segs.is_empty() {
        return Ok(None);
    }
    let runs = load::load_runs(dir)?;
    let cell_of: std::collections::HashMap<&str, &Vec<load::Value>> = runs
        .rows
        .iter()
        .filter(|r| r.status == "ok")
        .map(|r| (r.run_id.as_str(), &r.cell))
        .collect();
    // Segment order: by mean entry time over the runs (the course order), then name.
    let mut first: std::collections::BTreeMap<&str, (f64, usize)> = Default::default();
    for s in &segs {
        let e = first.entry(s.segment.as_str()).or_insert((0.0, 0));
        e.0 += s.t_enter_s;
        e.1 += 1;
    }
    let mut order: Vec<(&str, f64)> = first.iter().map(|(k, v)| (*k, v.0 / v.1 as f64)).collect();
    order.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(b.0)));
    let rank: std::collections::HashMap<&str, usize> = order
        .iter()
        .enumerate()
        .map(|(i, (k, _))| (*k, i))
        .collect();
    type Acc<'a> = Vec<&'a SegmentRow>;
    let mut acc: std::collections::BTreeMap<(Vec<load::Value>, usize, &str), Acc> =
        Default::default();
    for s in &segs {
        let Some(cell) = cell_of.get(s.run_id.as_str()) else {
            continue;
        };
        acc.entry((
            (*cell).clone(),
            rank[s.segment.as_str()],
            s.segment.as_str(),
        ))
        .or_default()
        .push(s);
    }
    let mut headers: Vec<String> = runs.swept.clone();
    headers.extend(
        [
            "segment",
            "runs",
            "M1 mean ± std [m]",
            "M1 max mean [m]",
            "broke in it [%]",
        ]
        .map(String::from),
    );
    let mut csv_headers: Vec<String> = runs.swept.clone();
    csv_headers.extend(
        [
            "segment",
            "runs",
            "m1_mean_m",
            "m1_std_m",
            "m1_max_mean_m",
            "broke_pct",
        ]
        .map(String::from),
    );
    let mut align = vec![Align::Right; headers.len()];
    align[runs.swept.len()] = Align::Left;
    let mut table = Table {
        headers,
        align,
        csv_headers,
        ..Default::default()
    };
    for ((cell, _, seg), v) in &acc {
        let st = aggregate::SegmentStats::of(v.iter().copied());
        let (m, sd, mx) = (st.m1_mean_m, st.m1_std_m, st.m1_max_mean_m);
        let broke = 100.0 * st.broke as f64 / st.rows as f64;
        let c: Vec<String> = cell.iter().map(|x| x.to_string()).collect();
        let mut r = c.clone();
        r.extend([
            seg.to_string(),
            v.len().to_string(),
            format!("{} ± {}", num(m, 3), num(sd, 3)),
            num(mx, 3),
            num(broke, 1),
        ]);
        table.rows.push(r);
        let mut cr = c;
        cr.extend([
            seg.to_string(),
            v.len().to_string(),
            raw(m),
            raw(sd),
            raw(mx),
            raw(broke),
        ]);
        table.csv_rows.push(cr);
    }
    Ok(Some(Section {
        title: "M1 per course segment (Fig 7.20c)".into(),
        slug: "m1_by_segment".into(),
        table,
        notes: vec![
            "Per cell and segment, in course order: mean ± std over the ok runs of the \
             segment's time-mean M1; 'broke in it' = runs whose formation broke inside the \
             segment (MODEL §9)."
                .into(),
        ],
    }))
}
