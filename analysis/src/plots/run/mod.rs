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

use plotters::prelude::*;

use super::canvas::{self, Area, font};
use super::data::{RunInfo, Scene, Series};

mod time_panels;
mod trajectories;

pub use time_panels::{bearings, estimates, range_errors};
pub use trajectories::trajectories;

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

    /// True formation heading per time \[deg\], unwrapped (see the module notes).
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

    /// |e_ij − e_ij,d| of every designed edge per time \[m\], with the edge.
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

/// `c` at half brightness (outlines of filled marks).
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

/// Draws the title and subtitle strip of a figure and returns the area below it.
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_are_moved_near_the_reference() {
        assert!((near(179.0, -179.0) - (-181.0)).abs() < 1e-9);
        assert!((near(10.0, 725.0) - 730.0).abs() < 1e-9);
    }
}
