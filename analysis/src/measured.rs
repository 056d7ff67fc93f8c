//! Measured and modelled figures of the sensor tables (Tables 7.1 and 7.2).
//!
//! A figure the simulation only configures (the camera's 150 ms delay, the IR channel's 20 ms
//! latency) is no result: it appears as `modelled: …` in its own column beside the thesis's
//! figure, never in the measured one. A figure computed from the rows is measured, and its row
//! says how. [`Figure`] keeps the two apart by type, so a section cannot put one in the other's
//! column.

use crate::tables::{Align, Table};

/// Our side of one quantity.
#[derive(Clone, Debug, PartialEq)]
pub enum Figure {
    /// Computed from the data.
    Measured {
        /// The value, formatted with its unit.
        value: String,
        /// How it was computed (statistic, rows, positions).
        how: String,
    },
    /// A constant of the model, echoed by the data but not measured by it.
    Modelled {
        /// The configured value, formatted with its unit.
        value: String,
        /// Where it is set and why the data cannot measure it.
        source: String,
    },
}

/// One quantity of a sensor table.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorRow {
    /// The quantity and its statistic.
    pub quantity: String,
    /// The thesis's figure.
    pub thesis: String,
    /// Ours.
    pub ours: Figure,
}

impl SensorRow {
    /// A measured row.
    pub fn measured(quantity: &str, thesis: &str, value: String, how: &str) -> Self {
        Self {
            quantity: quantity.into(),
            thesis: thesis.into(),
            ours: Figure::Measured {
                value,
                how: how.into(),
            },
        }
    }

    /// A modelled row.
    pub fn modelled(quantity: &str, thesis: &str, value: String, source: &str) -> Self {
        Self {
            quantity: quantity.into(),
            thesis: thesis.into(),
            ours: Figure::Modelled {
                value,
                source: source.into(),
            },
        }
    }
}

/// Column of the measured figure in [`table`].
pub const MEASURED_COL: usize = 2;
/// Column of the modelled figure in [`table`].
pub const MODELLED_COL: usize = 3;

/// The rows as a table: quantity, the thesis's figure (`thesis_header`), measured, modelled,
/// and how the figure was obtained.
pub fn table(thesis_header: &str, rows: &[SensorRow]) -> Table {
    let mut t = Table {
        headers: vec![
            "quantity".into(),
            thesis_header.into(),
            "measured".into(),
            "modelled (not measured)".into(),
            "how".into(),
        ],
        align: vec![
            Align::Left,
            Align::Left,
            Align::Right,
            Align::Right,
            Align::Left,
        ],
        ..Default::default()
    };
    for r in rows {
        let (measured, modelled, how) = match &r.ours {
            Figure::Measured { value, how } => (value.clone(), "-".to_string(), how.clone()),
            Figure::Modelled { value, source } => (
                "-".to_string(),
                format!("modelled: {value}"),
                source.clone(),
            ),
        };
        t.rows.push(vec![
            r.quantity.clone(),
            r.thesis.clone(),
            measured,
            modelled,
            how,
        ]);
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modelled_figures_stay_out_of_the_measured_column() {
        let rows = [
            SensorRow::measured("rate [Hz]", "≈ 80", "81.6".into(), "detections / s"),
            SensorRow::modelled("latency [ms]", "< 50", "20".into(), "configured"),
        ];
        let t = table("thesis", &rows);
        assert_eq!(t.rows[0][MEASURED_COL], "81.6");
        assert_eq!(t.rows[0][MODELLED_COL], "-");
        assert_eq!(t.rows[1][MEASURED_COL], "-");
        assert_eq!(t.rows[1][MODELLED_COL], "modelled: 20");
    }
}
