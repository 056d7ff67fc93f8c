//! The §7.2.4 formations (Fig 7.19a analogue) as one figure: for each N, the desired positions
//! of the 1.7 m lattice arrowhead, its designed sensing/control edges, the formation heading
//! I_Fx, the front L1 and the hop groups L(k) — all from the engine's own construction
//! (`FormationSpec::from_config`, `hop_groups`), so the picture is the rule, not a drawing of
//! it. `cargo run --release -p analysis --example shapes -- DIR` writes it (the README's picture).

use std::path::{Path, PathBuf};

use engine::config::FormationConfig;
use engine::control::formation::FormationSpec;
use engine::control::steering::leader_follower::hop_groups;
use plotters::prelude::*;

use super::canvas::{self, Area, DrawResult, Figure, colour, font};
use crate::AnalysisError;

/// The lattice formations of N = `ns` at neighbour distance `edge_m`.
pub struct Shapes {
    /// Formation sizes, one panel each.
    pub ns: Vec<usize>,
    /// Desired neighbour distance \[m\].
    pub edge_m: f64,
}

fn spec(n: usize, edge_m: f64) -> FormationSpec {
    let cfg: FormationConfig = toml::from_str(&format!(
        "n_uav = {n}\nshape = \"lattice\"\nedge_m = {edge_m}\ngraph = \"nearest\"\nheading = \
         \"forward\"\nleader = 0"
    ))
    .expect("a valid formation table");
    FormationSpec::from_config(&cfg)
}

const PANEL: u32 = 300;
const COLS: usize = 4;

impl Figure for Shapes {
    fn size(&self) -> (u32, u32) {
        let rows = self.ns.len().div_ceil(COLS) as u32;
        (PANEL * COLS as u32, 60 + PANEL * rows)
    }

    fn draw(&self, root: &Area) -> DrawResult {
        let (top, body) = root.split_vertically(60);
        top.draw(&Text::new(
            format!(
                "§7.2.4 formations (Fig 7.19a analogue): {} m triangular-lattice arrowhead",
                self.edge_m
            ),
            (14, 8),
            font(20.0),
        ))?;
        top.draw(&Text::new(
            "designed edges (the only ones in the laws), I_Fx arrow = formation heading, \
             UAV i labelled i/L(k): hop group from the front L1"
                .to_string(),
            (14, 34),
            font(14.0).color(&RGBColor(90, 90, 90)),
        ))?;
        let rows = self.ns.len().div_ceil(COLS);
        let panels = body.split_evenly((rows, COLS));
        let half = 2.6 * self.edge_m;
        for (&n, area) in self.ns.iter().zip(panels) {
            let s = spec(n, self.edge_m);
            let hops = hop_groups(&s, s.leader);
            // The panels share one scale; the arrowhead grows backwards (−x) from the front.
            let cx = s.pos_f.iter().map(|p| p.x).sum::<f64>() / n as f64;
            let mut chart = ChartBuilder::on(&area)
                .margin(10)
                .caption(
                    format!(
                        "N = {n}: {} designed edges",
                        s.neighbours.iter().map(|v| v.len()).sum::<usize>() / 2
                    ),
                    font(16.0),
                )
                .build_cartesian_2d(-half..half, cx - half..cx + half)?;
            // Drawn with x up the page, as the thesis draws formations heading "up": the plot's
            // horizontal axis is the formation's −y, its vertical axis the formation's x.
            let at = |i: usize| (-s.pos_f[i].y, s.pos_f[i].x);
            for (i, nb) in s.neighbours.iter().enumerate() {
                for &j in nb.iter().filter(|&&j| j > i) {
                    chart.draw_series(std::iter::once(PathElement::new(
                        vec![at(i), at(j)],
                        RGBColor(120, 120, 120).stroke_width(2),
                    )))?;
                }
            }
            for (i, &k) in hops.iter().enumerate() {
                let c = colour(k);
                chart.draw_series(std::iter::once(Circle::new(at(i), 9, c.filled())))?;
                let (u, v) = at(i);
                chart.draw_series(std::iter::once(Text::new(
                    format!("{i}/L{}", k + 1),
                    (u + 0.18, v + 0.12),
                    font(13.0),
                )))?;
            }
            // I_Fx from the front UAV.
            let f = at(s.leader);
            chart.draw_series(std::iter::once(PathElement::new(
                vec![(f.0, f.1 + 0.3), (f.0, f.1 + 1.1)],
                BLACK.stroke_width(2),
            )))?;
            chart.draw_series(std::iter::once(Polygon::new(
                vec![
                    (f.0 - 0.15, f.1 + 1.0),
                    (f.0 + 0.15, f.1 + 1.0),
                    (f.0, f.1 + 1.35),
                ],
                BLACK.filled(),
            )))?;
            chart.draw_series(std::iter::once(Text::new(
                "I_Fx".to_string(),
                (f.0 + 0.2, f.1 + 1.25),
                font(13.0),
            )))?;
        }
        Ok(())
    }
}

/// Writes `DIR/formations.{png,svg}` for N = `ns`.
pub fn write(out: &Path, ns: &[usize], edge_m: f64) -> Result<Vec<PathBuf>, AnalysisError> {
    std::fs::create_dir_all(out).map_err(|source| AnalysisError::Io {
        path: out.to_owned(),
        source,
    })?;
    canvas::save(
        &Shapes {
            ns: ns.to_vec(),
            edge_m,
        },
        out,
        "formations",
    )
}
