//! The command timeline (§6.1.1's operator) at run time: the cursor that fires each event of the
//! script ([`super::script`]: [`Command`], [`Condition`], [`TimelineEvent`],
//! [`default_timeline`], re-exported here) when it is due and applies it to the UAVs' state
//! machines and to the steering layer.
//!
//! Conditions are the operator's decision, taken from what the experimenter sees (the truth); their
//! outcome reaches the UAVs only as commands.

pub use super::script::{Command, Condition, TimelineEvent, default_timeline};
use super::{SimEvent, Simulation, all_operating, all_tracked, true_m1};
use crate::autopilot::FlightCommand;
use nalgebra::Vector3;

/// The script at run time: the next event to fire, when the last one fired, and the clock of the
/// `converged` condition.
#[derive(Clone, Debug)]
pub(super) struct Timeline {
    script: Vec<TimelineEvent>,
    next: usize,
    last_fired_s: f64,
    /// Since when `converged` has held without a break (reset when an event fires).
    converged_since: Option<f64>,
    /// `metrics.converged_hold_s`: how long `converged` must hold [s].
    converged_hold_s: f64,
    /// Whether the event last returned by `next_due` fired on its `timeout_s`.
    timed_out: bool,
}

impl Timeline {
    /// The cursor at the start of `script`.
    pub(super) fn new(script: Vec<TimelineEvent>, converged_hold_s: f64) -> Self {
        Self {
            script,
            next: 0,
            last_fired_s: 0.0,
            converged_since: None,
            converged_hold_s,
            timed_out: false,
        }
    }

    /// Whether the event last returned by [`Self::next_due`] fired on its `timeout_s` rather
    /// than on its condition.
    pub(super) fn last_timed_out(&self) -> bool {
        self.timed_out
    }

    /// The next event if it is due at `t` (its time and delay have passed and its condition
    /// holds), marking it fired; `holds_now(c)` says whether `c` holds at this instant, and is
    /// asked only when an event waits for `c`. The convergence clock runs whenever the next event
    /// waits for it.
    pub(super) fn next_due(
        &mut self,
        t: f64,
        holds_now: impl FnOnce(Condition) -> bool,
    ) -> Option<&TimelineEvent> {
        let ev = self.script.get(self.next)?;
        if t + 1e-9 < ev.t_s || t + 1e-9 < self.last_fired_s + ev.delay_s {
            return None;
        }
        let (when, timeout_s) = (ev.when, ev.timeout_s);
        // The wait starts once the event's own time and delay have passed.
        let pending_since = ev.t_s.max(self.last_fired_s + ev.delay_s);
        let holds = match when {
            None => true,
            Some(c @ Condition::Converged) => {
                let now = holds_now(c);
                self.converged_long_enough(now, t)
            }
            Some(c @ Condition::AllTracked) => holds_now(c),
        };
        let timed_out = !holds && timeout_s.is_some_and(|to| t + 1e-9 >= pending_since + to);
        if !holds && !timed_out {
            return None;
        }
        self.timed_out = timed_out;
        self.next += 1;
        self.last_fired_s = t;
        self.converged_since = None;
        Some(&self.script[self.next - 1])
    }

    /// Whether `converged` (holding `now`) has held without a break for `converged_hold_s`;
    /// a break restarts the clock.
    fn converged_long_enough(&mut self, now: bool, t: f64) -> bool {
        if !now {
            self.converged_since = None;
            return false;
        }
        let since = *self.converged_since.get_or_insert(t);
        t - since >= self.converged_hold_s - 1e-9
    }
}

impl Simulation {
    /// Fires the due timeline events, in script order.
    pub(super) fn apply_timeline(&mut self, t: f64) {
        let m1_max = self.cfg.metrics.converged_m1_m;
        loop {
            let (vehicles, states, spec) = (&self.vehicles, &self.states, &self.spec);
            let due = self.timeline.next_due(t, |c| match c {
                Condition::Converged => all_operating(vehicles) && true_m1(states, spec) < m1_max,
                Condition::AllTracked => all_tracked(vehicles, spec),
            });
            let Some(ev) = due.cloned() else { return };
            if self.timeline.last_timed_out() {
                self.events.push(SimEvent {
                    t_s: t,
                    uav: usize::MAX,
                    what: format!("{:?}_timed_out", ev.command).to_lowercase(),
                });
            }
            self.fire(&ev, t);
        }
    }

    /// Applies one fired event: formation-wide commands to the steering layer, the others to
    /// their target UAVs (`uav`, or every UAV; `vgoto`'s default is the leader), each logged.
    fn fire(&mut self, ev: &TimelineEvent, t: f64) {
        let h = self.spec.height_m;
        let targets: Vec<usize> = match (ev.command, ev.uav) {
            (_, Some(u)) => vec![u],
            (Command::Vgoto, None) => vec![self.spec.leader],
            (_, None) => (0..self.vehicles.len()).collect(),
        };
        match ev.command {
            Command::Fgoto => self.steering.set_fgoto([
                ev.v_mps[0],
                ev.v_mps[1],
                ev.z_m.unwrap_or(h),
                ev.yaw_rate_dps.to_radians(),
            ]),
            Command::Steer => self.steering.start(t),
            Command::FormationConfig => self.steering.set_fgoto([0.0, 0.0, h, 0.0]),
            _ => {}
        }
        for u in targets {
            let v = &mut self.vehicles[u];
            match ev.command {
                Command::FormationConfig => {
                    v.vgoto_l = Vector3::zeros();
                    v.vgoto_yaw_rate = 0.0;
                    v.z_cmd_m = h;
                }
                Command::Takeoff => {
                    v.fsm.command(FlightCommand::Takeoff, t);
                }
                Command::Operate => {
                    v.fsm.command(FlightCommand::Operate, t);
                }
                Command::Formation => v.formation_on = true,
                Command::Stop => {
                    v.formation_on = false;
                    v.fsm.command(FlightCommand::Stop, t);
                }
                Command::Land => {
                    v.formation_on = false;
                    v.fsm.command(FlightCommand::Land, t);
                }
                Command::Vgoto => {
                    v.vgoto_l = Vector3::from(ev.v_mps);
                    v.vgoto_yaw_rate = ev.yaw_rate_dps.to_radians();
                    if let Some(z) = ev.z_m {
                        v.z_cmd_m = z;
                    }
                }
                Command::Fgoto | Command::Steer => {}
            }
            self.events.push(SimEvent {
                t_s: t,
                uav: u,
                what: format!("{:?}", ev.command).to_lowercase(),
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fired(tl: &mut Timeline, t: f64, holds: bool) -> Option<Command> {
        tl.next_due(t, |_| holds).map(|e| e.command)
    }

    #[test]
    fn a_timed_out_wait_fires_at_its_timeout_and_not_before() {
        let ev = TimelineEvent {
            when: Some(Condition::Converged),
            timeout_s: Some(5.0),
            ..TimelineEvent::at(2.0, Command::Steer)
        };
        let mut tl = Timeline::new(vec![ev], 1.0);
        // Never converged: pending from t = 2 s, so it fires at 7 s, flagged as timed out.
        assert_eq!(fired(&mut tl, 6.9, false), None);
        assert_eq!(fired(&mut tl, 7.0, false), Some(Command::Steer));
        assert!(tl.last_timed_out());
        // Converged well before the timeout: fires on the condition, not flagged.
        let ev = TimelineEvent {
            when: Some(Condition::Converged),
            timeout_s: Some(5.0),
            ..TimelineEvent::at(2.0, Command::Steer)
        };
        let mut tl = Timeline::new(vec![ev], 1.0);
        assert_eq!(fired(&mut tl, 2.0, true), None);
        assert_eq!(fired(&mut tl, 3.0, true), Some(Command::Steer));
        assert!(!tl.last_timed_out());
    }

    #[test]
    fn a_timeout_needs_a_condition() {
        let ev = TimelineEvent {
            timeout_s: Some(5.0),
            ..TimelineEvent::at(2.0, Command::Steer)
        };
        assert_eq!(ev.issues().len(), 1);
        assert_eq!(ev.issues()[0].key, "timeout_s");
    }

    #[test]
    fn events_fire_in_order_after_their_time_and_delay() {
        let mut tl = Timeline::new(
            vec![
                TimelineEvent::at(1.0, Command::Takeoff),
                TimelineEvent {
                    delay_s: 2.0,
                    ..TimelineEvent::at(0.0, Command::Operate)
                },
            ],
            0.0,
        );
        assert_eq!(fired(&mut tl, 0.5, true), None);
        assert_eq!(fired(&mut tl, 1.0, true), Some(Command::Takeoff));
        assert_eq!(fired(&mut tl, 2.5, true), None);
        assert_eq!(fired(&mut tl, 3.0, true), Some(Command::Operate));
        assert_eq!(fired(&mut tl, 10.0, true), None);
    }

    #[test]
    fn an_events_issues_are_keyed_relative_to_it_in_field_order() {
        assert!(TimelineEvent::at(0.0, Command::Takeoff).issues().is_empty());
        let ev = TimelineEvent {
            uav: Some(usize::MAX),
            v_mps: [0.0, f64::INFINITY, 0.0],
            ..TimelineEvent::at(-1.0, Command::Vgoto)
        };
        let keys: Vec<String> = ev.issues().into_iter().map(|i| i.key).collect();
        // `uav` is the root's check (it needs `formation.n_uav`).
        assert_eq!(keys, ["t_s", "v_mps"]);
    }

    #[test]
    fn converged_must_hold_without_a_break() {
        let ev = TimelineEvent {
            when: Some(Condition::Converged),
            ..TimelineEvent::at(0.0, Command::Stop)
        };
        let mut tl = Timeline::new(vec![ev], 1.0);
        assert_eq!(fired(&mut tl, 0.0, true), None);
        assert_eq!(fired(&mut tl, 0.5, false), None);
        // The break restarted the clock at 0.6 s.
        assert_eq!(fired(&mut tl, 0.6, true), None);
        assert_eq!(fired(&mut tl, 1.5, true), None);
        assert_eq!(fired(&mut tl, 1.6, true), Some(Command::Stop));
    }
}
