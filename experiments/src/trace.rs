//! The trace of a run beyond its `series` rows: the `tracks` table (what each UAV's tracker
//! estimates of each designed neighbour, Eqs 4.4–4.6, beside detectability in truth) at the
//! series times, and the `events` table (the simulation's own log plus the metrics' `break`,
//! `recover` and contact events from ground truth) at every control period. It reads the
//! simulation and the metrics after each step and never feeds anything back, so a traced run's
//! metrics are those of the untraced run.

use crate::metrics::MetricsAccumulator;
use crate::record::{EventRow, TrackRow};
use engine::sim::Simulation;

/// Collects a traced run's `tracks` and `events` rows.
#[derive(Debug, Default)]
pub struct Tracer {
    run_id: String,
    /// Events of `Simulation::events` already copied.
    sim_seen: usize,
    /// Obstacle contacts already reported.
    obstacle_contacts: u64,
    /// The formation is broken now (a `break` was logged and no `recover` since).
    broken: bool,
    /// The rows so far.
    pub tracks: Vec<TrackRow>,
    /// The rows so far.
    pub events: Vec<EventRow>,
}

impl Tracer {
    /// A tracer for run `run_id`.
    pub fn new(run_id: &str) -> Self {
        Self {
            run_id: run_id.to_string(),
            ..Self::default()
        }
    }

    /// After every control-period sample of the metrics: the new events.
    pub fn events(&mut self, sim: &Simulation, metrics: &MetricsAccumulator) {
        let t = sim.t_s();
        for e in &sim.events()[self.sim_seen..] {
            self.events.push(EventRow {
                run_id: self.run_id.clone(),
                t_s: e.t_s,
                uav: if e.uav == usize::MAX {
                    -1
                } else {
                    e.uav as i64
                },
                source: "sim",
                event: e.what.clone(),
            });
        }
        self.sim_seen = sim.events().len();
        let mut push = |uav: i64, event: String| {
            self.events.push(EventRow {
                run_id: self.run_id.clone(),
                t_s: t,
                uav,
                source: "metrics",
                event,
            })
        };
        for (i, j) in metrics.contact_onsets() {
            push(i as i64, format!("contact {i} {j}"));
        }
        let oc = sim.obstacle_contacts();
        if oc > self.obstacle_contacts {
            push(
                -1,
                format!("obstacle_contact {}", oc - self.obstacle_contacts),
            );
            self.obstacle_contacts = oc;
        }
        // MODEL §9: a break is the break rule turning true; a recovery is the whole designed
        // graph detectable again for T_rec (the run's `recovered`, per episode).
        if !self.broken && metrics.breaking(t) {
            self.broken = true;
            push(-1, "break".into());
        } else if self.broken
            && metrics
                .whole_since()
                .is_some_and(|ws| t - ws >= metrics.t_rec_s())
        {
            self.broken = false;
            push(-1, "recover".into());
        }
    }

    /// At a series time: one `tracks` row per (UAV, designed neighbour).
    pub fn tracks(&mut self, sim: &Simulation) {
        let t = sim.t_s();
        for (i, v) in sim.vehicles().iter().enumerate() {
            for &j in &sim.spec().neighbours[i] {
                let track = v.tracker.get(j).filter(|_| v.tracker.is_tracked(j));
                let (pos, yaw) = track.map_or(([f64::NAN; 3], f64::NAN), |tr| {
                    let x = tr.rel_pos_l();
                    ([x.x, x.y, x.z], tr.rel_yaw().to_degrees())
                });
                self.tracks.push(TrackRow {
                    run_id: self.run_id.clone(),
                    t_s: t,
                    uav: i as i64,
                    target: j as i64,
                    tracked: track.is_some(),
                    detectable: sim.detectable(i, j),
                    est_rel_pos_l: pos,
                    est_rel_yaw_deg: yaw,
                });
            }
        }
    }
}
