//! The sections read from `measurements` (sensor characterisation runs, §7.1): the Table 7.2
//! analogue for the IR system and, when present, the camera's Table 7.1 and Fig 7.6. Every
//! figure is measured from the rows, except the sensors' delays, which the table only echoes
//! from the configuration: those are shown as modelled ([`measured`]).

use std::path::Path;

use super::Section;
use crate::AnalysisError;
use crate::camera_table::CameraMeasurement;
use crate::schema::Table as DataTable;
use crate::{camera_table, ir_table, load, measured};

/// The Table 7.2 analogue (IR), with the thesis's bounds beside the measured figures and the
/// modelled latency in its own column ([`measured`]).
pub fn ir_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    if load::table_files(dir, DataTable::Measurements)?.is_empty() {
        return Ok(None);
    }
    Ok(ir_section_of(&ir_table::load_rows(dir, "ir")?))
}

/// [`ir_section`] of rows already read; `None` without rows.
pub fn ir_section_of(rows: &[ir_table::MeasRow]) -> Option<Section> {
    if rows.is_empty() {
        return None;
    }
    // The first 0.1 s of each static pose is the EKF's initialisation (Fig 5.15), not a
    // steady-state measurement.
    let t = ir_table::table7_2(rows, 0.1);
    let s = ir_table::summary(&t, 3.0);
    let table = measured::table("thesis (Table 7.2)", &ir_table::rows(&t, &s));
    let notes = ir_table::render(&t).lines().map(str::to_string).collect();
    Some(Section {
        title: "IR relative positioning — Table 7.2 analogue".into(),
        slug: "table7_2_ir".into(),
        table,
        notes,
    })
}

/// The camera rows of the `measurements` table of `dir`; `None` without the table.
pub(crate) fn camera_rows(dir: &Path) -> Result<Option<Vec<CameraMeasurement>>, AnalysisError> {
    let files = load::table_files(dir, DataTable::Measurements)?;
    if files.is_empty() {
        return Ok(None);
    }
    let checked = crate::integrity::checked(dir, &[DataTable::Measurements])?;
    let mut batches = Vec::new();
    for f in checked.files(dir, DataTable::Measurements)? {
        batches.extend(checked.read_kept(&f)?);
    }
    let rows = camera_table::rows_from_batches(&batches).map_err(|e| AnalysisError::Format {
        path: dir.join(DataTable::Measurements.dir_name()),
        message: e.to_string(),
    })?;
    Ok((!rows.is_empty()).then_some(rows))
}

/// The Table 7.1 analogue (camera): the thesis's figures beside the measured ones, the
/// modelled delay in its own column ([`measured`]).
pub fn camera_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    Ok(camera_rows(dir)?.and_then(|r| camera_section_of(&r)))
}

/// [`camera_section`] of rows already read; `None` without rows.
pub fn camera_section_of(rows: &[CameraMeasurement]) -> Option<Section> {
    if rows.is_empty() {
        return None;
    }
    let t = camera_table::table_7_1(&camera_table::per_position(rows));
    Some(Section {
        title: "Camera relative positioning — Table 7.1 analogue".into(),
        slug: "table7_1_camera".into(),
        table: measured::table("thesis (Table 7.1)", &camera_table::rows(&t)),
        notes: vec![
            "Errors are maxima in the thesis's sense: the 99.7 % quantile per static position, \
             the worst position (mean over the same detections in brackets)."
                .into(),
            fitted_note(),
        ],
    })
}

/// The camera's range rows are a calibration: the `real` preset's pixel-noise σ (0.25 px,
/// truncated at 2.5 px) was **fitted** so that they meet Table 7.1. Beside them, what Eq 5.6
/// predicts with the thesis's own δp = 2.5 px (§7.1.1.2, L8940) for this camera.
fn fitted_note() -> String {
    let (f, l, dp) = (220.0, 0.28, 2.5);
    format!(
        "[fitted] The range rows (≤ 3 m, > 3 m, ‖Δx‖) calibrate the camera model, they are not \
         evidence for it: the real preset's pixel noise (Gaussian σ 0.25 px, truncated at \
         2.5 px) was set so that they meet Table 7.1. Eq 5.6 with the thesis's δp = {dp} px \
         (f = {f} px, l = {l} m) predicts {:.3} m at 3 m and {:.3} m at 3.5 m.",
        camera_table::eq_5_6(3.0, l, f, dp),
        camera_table::eq_5_6(3.5, l, f, dp)
    )
}

/// The optics of the camera the dataset in `dir` simulated (its first run's resolved
/// scenario), else the thesis's real camera.
pub(crate) fn camera_optics(dir: &Path) -> camera_table::Optics {
    crate::plots::data::load_run_infos(dir)
        .ok()
        .and_then(|runs| {
            runs.iter()
                .find_map(|r| camera_table::Optics::of_config_toml(&r.config_toml))
        })
        .unwrap_or(camera_table::Optics::REAL)
}

/// The Fig 7.6 comparison (Eq 5.6 predicted vs measured maximum range error) with the optics of
/// the simulated camera (the real camera: f = 220 px, l = 0.28 m, δp = 2.5 px).
pub fn fig7_6_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    let Some(rows) = camera_rows(dir)? else {
        return Ok(None);
    };
    let o = camera_optics(dir);
    let st = camera_table::per_position(&rows);
    Ok(Some(Section {
        title: "Camera range error against Eq 5.6 — Fig 7.6 analogue".into(),
        slug: "fig7_6_camera".into(),
        table: camera_table::fig_7_6_table(&camera_table::fig_7_6(&st, o.f_px, o.l_m, o.dp_px)),
        notes: vec![format!(
            "measured = the worst 99.7 % quantile of |Δrange| over the nominal positions at \
             that range; Eq 5.6 δe = e²/(l f) δp with the simulated camera's f = {:.0} px, \
             l = {} m, δp = {} px (preset {}; see analysis::camera_table).",
            o.f_px, o.l_m, o.dp_px, o.preset
        )],
    }))
}

/// The whole characterisation grid per range against the thesis's model (Eq 5.6, Eq 5.8), the
/// ψ_ij error distribution and the detection rate.
pub fn camera_grid_section(dir: &Path) -> Result<Option<Section>, AnalysisError> {
    let Some(rows) = camera_rows(dir)? else {
        return Ok(None);
    };
    let o = camera_optics(dir);
    let st = camera_table::per_position(&rows);
    let rr = camera_table::per_range(&rows, &st, &o);
    Ok(Some(Section {
        title: "Camera characterisation per range — Eqs 5.6, 5.8, ψ_ij, detection".into(),
        slug: "camera_grid".into(),
        table: camera_table::per_range_table(&rr, &o),
        notes: vec![format!(
            "preset {}, δp = {} px, per-blob bound {} px. Per range over every position of the \
             grid (bearings, elevations, target yaw and pitch; each seed's position counted \
             apart): positions with any detection; frames detected after the first detection; \
             range q99.7 the worst nominal position (Eq 5.6 without the cosine); bearing q99.7 \
             the worst position (Eq 5.8 without the cosine: δp/f); ψ_ij the median over \
             positions of their median error, the worst position's median and q99.7, and the \
             share of detections beyond 15°.",
            o.preset, o.dp_px, o.blob_px
        )],
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measured::{MEASURED_COL, MODELLED_COL};

    /// One static camera position at 2 m, nominal attitude: a processed frame every 50 ms for
    /// 6 s, detected from 1 s on, every row carrying the configured delay `delay_s`.
    fn camera_rows(delay_s: f64) -> Vec<CameraMeasurement> {
        (0..=120)
            .map(|k| crate::camera_table::test_row_at_2m(k as f64 * 0.05, k >= 20, delay_s))
            .collect()
    }

    /// One static IR position at 2 m: a report every 12 ms for 6 s, each detected, each carrying
    /// the configured latency `latency_s`.
    fn ir_rows(latency_s: f64) -> Vec<ir_table::MeasRow> {
        (0..500)
            .map(|k| ir_table::MeasRow {
                pose: 0,
                t_s: k as f64 * 0.012,
                detected: true,
                true_range_m: 2.0,
                true_bearing_deg: 0.0,
                true_elevation_deg: 0.0,
                err_range_m: 0.02,
                err_bearing_deg: 1.0,
                err_elevation_deg: 1.0,
                err_rel_yaw_deg: Some(2.0),
                err_pos_m: 0.03,
                err_vel_mps: None,
                latency_s,
            })
            .collect()
    }

    fn row<'a>(s: &'a Section, quantity: &str) -> &'a [String] {
        s.table
            .rows
            .iter()
            .find(|r| r[0].starts_with(quantity))
            .unwrap_or_else(|| panic!("no `{quantity}` row"))
    }

    #[test]
    fn the_modelled_delay_is_never_in_the_measured_column() {
        // An odd delay, so its digits cannot hide in another figure.
        let cam = camera_section_of(&camera_rows(0.137)).unwrap();
        assert_eq!(cam.table.headers[MEASURED_COL], "measured");
        let delay = row(&cam, "delay");
        assert_eq!(delay[MEASURED_COL], "-");
        assert_eq!(delay[MODELLED_COL], "modelled: 137 ms");
        assert!(
            cam.table
                .rows
                .iter()
                .all(|r| !r[MEASURED_COL].contains("137")),
            "{:?}",
            cam.table.rows
        );
        // The measured frequency is measured, with how, and nothing modelled beside it.
        let freq = row(&cam, "frequency");
        assert_eq!(freq[MEASURED_COL], "20.0 Hz");
        assert_eq!(freq[MODELLED_COL], "-");
        assert!(freq[4].contains("mean over 1 positions"), "{}", freq[4]);
        // The range rows are labelled a calibration, with Eq 5.6's prediction for δp = 2.5 px.
        let fitted = cam
            .notes
            .iter()
            .find(|n| n.starts_with("[fitted]"))
            .unwrap();
        assert!(
            fitted.contains("0.365 m at 3 m") && fitted.contains("0.497 m at 3.5 m"),
            "{fitted}"
        );

        let ir = ir_section_of(&ir_rows(0.023)).unwrap();
        let lat = row(&ir, "latency");
        assert_eq!(lat[MEASURED_COL], "-");
        assert_eq!(lat[MODELLED_COL], "modelled: 0.023");
        assert!(
            ir.table
                .rows
                .iter()
                .all(|r| !r[MEASURED_COL].contains("0.023"))
        );
        assert!(
            ir.notes.iter().any(|n| n.contains("modelled: 23 ms")),
            "{:?}",
            ir.notes
        );
    }

    #[test]
    fn rates_are_measured_from_the_capture_times() {
        // Camera: 101 detections 50 ms apart after the first at 1 s → (101 − 1) / 5 s = 20 Hz.
        let st = camera_table::per_position(&camera_rows(0.15));
        assert_eq!(st[0].n_detected, 101);
        assert!((st[0].rate_hz - 20.0).abs() < 1e-9, "{}", st[0].rate_hz);
        let t = camera_table::table_7_1(&st);
        assert_eq!(t.rate_positions, 1);
        assert!((t.delay_s - 0.15).abs() < 1e-12);
        // The grid's farthest nominal range was detected: a lower bound.
        assert_eq!(t.grid_max_range_m, t.max_range_m);
        // IR: 491 reports after the 0.1 s settling (t = 0.108 … 5.988 s) over the span from
        // 0.1 s plus one period: 491 / (5.888 × 491 / 490) = 490 / 5.888 Hz ≈ 83.2 Hz.
        let ir = ir_table::table7_2(&ir_rows(0.02), 0.1);
        let p = &ir.poses[0];
        assert_eq!(p.n, 491);
        assert!((p.rate_hz - 490.0 / 5.888).abs() < 1e-6, "{}", p.rate_hz);
        assert!((ir.latency_s - 0.02).abs() < 1e-12);
        // Half the reports lost: half the rate.
        let mut half = ir_rows(0.02);
        for (k, r) in half.iter_mut().enumerate() {
            r.detected = k % 2 == 0;
        }
        let h = ir_table::table7_2(&half, 0.1).poses[0].rate_hz;
        assert!((h / p.rate_hz - 245.0 / 491.0).abs() < 1e-9, "{h}");
    }
}
