//! The ablation of the beyond-the-thesis additions (`sweeps/ablation_*.toml`): the thesis's laws
//! with one addition switched on at a time (and, as a last row, all of them), per mode: M1, its
//! per-seed difference from the thesis's laws, M2 with its Wilson interval, and how the
//! formation follows the command.
//!
//! The factors are read from the dataset alone: the boolean swept keys are the switches; each
//! takes one value in most cells (the thesis's, off; `false` on a tie) — the *reference* value; the cell where
//! every switch takes it is the thesis's laws, and every other cell is named by the switches that
//! differ. The other swept keys (the mode, N, …) are the context each comparison is made in.

use std::collections::BTreeMap;

use super::{PAIRED_T, by_seed, follow_text, m2_counts, pct, pm, pooled, slug};
use crate::load::{Run, Runs, Value};
use crate::report::Section;
use crate::stats::Paired;
use crate::tables::Table;

/// The factor of each cell — "thesis's laws", the switch whose value differs from its
/// reference value, or "all N on" — and its context (the other swept values).
fn factor_names(runs: &Runs) -> BTreeMap<Vec<Value>, (String, String)> {
    let switch: Vec<bool> = (0..runs.swept.len())
        .map(|i| {
            runs.rows
                .iter()
                .all(|r| matches!(r.cell.get(i), Some(Value::Bool(_))))
        })
        .collect();
    let mut cells: Vec<Vec<Value>> = runs.rows.iter().map(|r| r.cell.clone()).collect();
    cells.sort();
    cells.dedup();
    // The reference value of each key: the one most cells take.
    let reference: Vec<Option<Value>> = (0..runs.swept.len())
        .map(|i| {
            let mut count: BTreeMap<&Value, usize> = BTreeMap::new();
            for c in &cells {
                if let Some(v) = c.get(i) {
                    *count.entry(v).or_default() += 1;
                }
            }
            // A tie (two switches: off, a, b, both) goes to `false`: every addition of the
            // departures table is a switch the thesis's laws turn off.
            count
                .into_iter()
                .max_by_key(|(v, n)| (*n, **v == Value::Bool(false)))
                .map(|(v, _)| v.clone())
        })
        .collect();
    cells
        .into_iter()
        .map(|c| {
            let diff: Vec<String> = c
                .iter()
                .enumerate()
                .filter(|(i, v)| switch[*i] && reference[*i].as_ref() != Some(*v))
                .map(|(i, v)| format!("{} = {v}", runs.swept[i]))
                .collect();
            let name = if diff.is_empty() {
                "thesis's laws".to_string()
            } else if diff.len() > 1 {
                format!("all {} on", diff.len())
            } else {
                diff[0].clone()
            };
            let context: Vec<String> = c
                .iter()
                .enumerate()
                .filter(|(i, _)| !switch[*i])
                .map(|(i, v)| {
                    if runs.swept[i] == "steering.mode" {
                        v.to_string()
                    } else {
                        format!("{} = {v}", runs.swept[i])
                    }
                })
                .collect();
            (c, (name, context.join(", ")))
        })
        .collect()
}

/// The ablation table of one dataset (`name`).
pub(super) fn ablation_section(name: &str, runs: &Runs) -> Section {
    let names = factor_names(runs);
    // (factor, mode) → runs, in the order: thesis's laws, single factors, all on.
    let mut groups: BTreeMap<(String, u8, String), Vec<&Run>> = BTreeMap::new();
    for r in &runs.rows {
        let (f, context) = names.get(&r.cell).cloned().unwrap_or_default();
        let rank = if f == "thesis's laws" {
            0
        } else if f.starts_with("all ") {
            2
        } else {
            1
        };
        groups.entry((context, rank, f)).or_default().push(r);
    }
    let base: BTreeMap<String, BTreeMap<u64, f64>> = groups
        .iter()
        .filter(|((_, rank, _), _)| *rank == 0)
        .map(|((context, _, _), rs)| (context.clone(), by_seed(rs, |r| r.m1_mean_m)))
        .collect();
    let headers = [
        "mode and cell",
        "addition",
        "M1 mean ± std [m]",
        "Δ M1 vs thesis's laws [m] (paired t)",
        "M2 (Wilson 95 %)",
        "follow: achieved / commanded",
        "ok runs",
    ];
    let mut t = Table::new(&headers, 2);
    for ((context, rank, f), rs) in &groups {
        let (m, s, ok) = pooled(rs);
        let d = if *rank == 0 {
            "-".to_string()
        } else {
            base.get(context)
                .map(|b| Paired::of(&by_seed(rs, |r| r.m1_mean_m), b).describe(3, ""))
                .unwrap_or_else(|| "-".into())
        };
        t.rows.push(vec![
            context.clone(),
            f.clone(),
            pm(m, s),
            d,
            pct(&m2_counts(rs)),
            follow_text(rs),
            format!("{ok}/{}", rs.len()),
        ]);
    }
    Section {
        title: format!("Ablation — one addition at a time on the thesis's laws ({name})"),
        slug: format!("ablation_{}", slug(name)),
        table: t,
        notes: vec![format!(
            "Each row switches on the addition named (docs/DEPARTURES.md) on top of the \
             thesis's laws, the others off; 'all N on' switches on every one. M1 pools the \
             instantaneous samples of the ok runs; Δ M1 is the mean per-seed difference from \
             the thesis's laws in the same mode with its 95 % interval ({PAIRED_T}); M2 counts \
             every run with a row (diverged and panicked runs are failures). Follow is the mean \
             over ok runs of follow_speed_ratio (achieved speed of the true centroid over the \
             commanded formation speed, over the translations) and follow_turn_ratio (achieved \
             turn rate of the best-fit rotation of the true positions over u_wfz, over the \
             rotations; '-' where the command never turns the formation, as for the LF leader)."
        )],
    }
}

#[cfg(test)]
mod tests {
    use super::super::fake::run;
    use super::*;

    /// Two switches `a` and `b` in one mode: thesis's laws, `a` alone (M1 + 0.1 m), `b` alone
    /// (M1 unchanged), both on; four seeds each.
    fn dataset() -> Runs {
        let mut rows = Vec::new();
        for (a, b, step) in [
            (false, false, 0.0),
            (true, false, 0.1),
            (false, true, 0.0),
            (true, true, 0.1),
        ] {
            for seed in 0..4u64 {
                let mut r = run(super::super::VS, 4, 0.0, seed, 0.2 + step, "ok");
                r.m1_mean_m += 0.001 * seed as f64;
                r.cell = vec![
                    Value::Str(super::super::VS.into()),
                    Value::Bool(a),
                    Value::Bool(b),
                ];
                rows.push(r);
            }
        }
        Runs {
            dir: "t".into(),
            sweeps: vec!["ablation_t".into()],
            swept: vec!["steering.mode".into(), "a".into(), "b".into()],
            rows,
            duplicates: 0,
            warnings: Vec::new(),
        }
    }

    #[test]
    fn each_cell_is_named_by_the_switch_it_turns_on_and_compared_with_the_thesis_laws() {
        let s = ablation_section("t", &dataset());
        let names: Vec<&str> = s.table.rows.iter().map(|r| r[1].as_str()).collect();
        assert_eq!(names, ["thesis's laws", "a = true", "b = true", "all 2 on"]);
        assert!(s.table.rows.iter().all(|r| r[0] == super::super::VS));
        assert_eq!(s.table.rows[0][3], "-");
        assert!(
            s.table.rows[1][3].starts_with("Δ +0.100"),
            "{}",
            s.table.rows[1][3]
        );
        assert!(s.table.rows[2][3].starts_with("Δ 0.000"));
    }
}
