//! The start-up of a neighbour's EKF, thesis Fig 5.15 (§5.1.2.2, L5855–5867; MODEL §6): the
//! guess placed from the strongest RSS ([`PoseEkf::initialise`]) turned into four quarter-turn
//! hypotheses about that beacon, each fitted to the whole first report by the iterated update,
//! the best fit kept.

use super::config::EstimatorConfig;
use super::geometry::IrGeometry;
use super::pose_ekf::PoseEkf;
use super::rss::RssSample;
use super::select_and_update;
use super::selection::{SelectionRule, SortKey};

/// Largest number of Gauss–Newton iterates of the iterated update that fits the first report
/// under each ψ_ij hypothesis at initialisation ([`PoseEkf::iterated_update`]). [chosen] 20:
/// from the Fig 5.15 guess the fit converges in well under that; the cap only bounds the work.
const INIT_MAX_ITERATIONS: usize = 20;

/// Fig 5.15's initialisation on the first report after `ekf.initialise` placed the marker from
/// its strongest RSS (of beacon `beacon`). Fig 5.15 guesses ψ_ij from "the strongest beacon
/// faces the observer"; on the 90°-symmetric marker a wrong guess is a mirrored minimum the EKF
/// keeps (whole static dwells 180° off). Each quarter-turn about the strongest beacon is a
/// hypothesis; each is fitted to the whole report by the iterated update from the Fig 5.15 prior
/// P = I, and the one whose fit explains the report best (lowest mean squared relative RSS
/// residual; at the 2.6 m, 15° pose where the guess had failed, the mirrored fit leaves 12 %
/// r.m.s., the right one 1.6 %, as the 2 % noise) becomes the filter, with its IEKF posterior
/// covariance: the report is fused once, not again. Only the sensor's own RSS enter. Falls back
/// to Fig 5.15's guess with one ordinary update if no fit converges. Returns (RSS fused, mask of
/// beacons used).
pub(super) fn start_from_quarter_turns(
    ekf: &mut PoseEkf,
    belief: &IrGeometry,
    est: &EstimatorConfig,
    samples: &[RssSample],
    beacon: u8,
    keys: &mut Vec<SortKey>,
    sel: &mut Vec<u16>,
) -> (u32, u32) {
    let base = *ekf;
    let mut best: Option<(f64, PoseEkf, (u32, u32))> = None;
    for q in 0..4 {
        let mut c = base;
        c.x = base.turned_about_beacon(belief, beacon, std::f64::consts::FRAC_PI_2 * q as f64);
        let used = c.iterated_update(belief, est, samples, INIT_MAX_ITERATIONS, keys, sel);
        if used.0 == 0 {
            continue;
        }
        let cost = c.residual(belief, samples, sel) / sel.len().max(1) as f64;
        if best.is_none_or(|b| cost < b.0) {
            best = Some((cost, c, used));
        }
    }
    match best {
        Some((_, c, used)) => {
            ekf.x = c.x;
            ekf.p = c.p;
            used
        }
        None => select_and_update(
            ekf,
            belief,
            est,
            &SelectionRule::new(est),
            samples,
            keys,
            sel,
        ),
    }
}
