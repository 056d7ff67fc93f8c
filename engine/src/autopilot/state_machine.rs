//! Low-level state machine of the auto-pilot, thesis §6.1.1 (commands L8050–8110, states
//! L8120–8135, safety triggers L8140–8170; Fig 6.3).
//!
//! DOWN →(takeoff) HOME →(height reached and held) WAITING →(operate) OPERATING;
//! OPERATING →(stop | leader lost) WAITING; HOME | WAITING | OPERATING →(land) LANDING →(touchdown)
//! DOWN. EMERGENCY_LANDING overrides every airborne state once the own height / velocity
//! measurements have been missing for `sensing_timeout_s`; it descends "gently" without a height
//! reference and turns the motors off after the expected touchdown time, then DOWN; take-off is
//! refused until measurements are back (§6.1.1, L8169).
//!
//! Choices: `operate` is accepted in HOME too (the formation controller holds the height itself),
//! so scripted scenarios need not wait for the climb. `LeaderBack` changes nothing: after a lost
//! leader the vehicle "is locked in hover mode until an operate or land command is issued"
//! (§6.1.1, L8156).

use super::AutopilotConfig;

/// The low-level flight modes (Fig 6.3 plus the emergency landing).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FlightMode {
    /// On the ground, motors off, waiting for take-off.
    Down,
    /// Climbing to / hovering at the home height.
    Home,
    /// Hovering, waiting to be operated or landed.
    Waiting,
    /// The formation controller decides.
    Operating,
    /// The height setpoint falls gradually to zero.
    Landing,
    /// Own sensing lost: open descent, then motors off.
    EmergencyLanding,
}

/// High-level commands (§6.1.1) and the formation layer's leader triggers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum FlightCommand {
    /// `takeoff`: DOWN → HOME.
    Takeoff,
    /// `operate`: HOME | WAITING → OPERATING.
    Operate,
    /// `stop`: OPERATING → WAITING (hover).
    Stop,
    /// `land`: HOME | WAITING | OPERATING → LANDING.
    Land,
    /// The formation leader's measurements stopped: OPERATING → WAITING.
    LeaderLost,
    /// The leader is tracked again (no mode change; see the module comment).
    LeaderBack,
}

/// What the outer loop must do in the current mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum OuterSetpoint {
    /// Rotors stopped (DOWN).
    MotorsOff,
    /// Hold height `z_d_m` \[m\] with zero velocity ([`super::hold_accel`]).
    Hold {
        /// Height setpoint \[m\].
        z_d_m: f64,
    },
    /// The formation controller decides.
    Formation,
    /// Descend at `rate_mps` [m/s] without a height reference ([`super::descend_accel`]).
    Descend {
        /// Descent speed [m/s] (positive down).
        rate_mps: f64,
    },
}

/// Why a mode changed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TransitionCause {
    /// A command was accepted.
    Command(FlightCommand),
    /// HOME height reached and held.
    HomeReached,
    /// Landing finished, motors off.
    Touchdown,
    /// Own height / velocity measurements missing longer than the timeout.
    SensingLost,
}

/// One mode change, for the caller's log.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transition {
    /// Simulation time \[s\].
    pub t_s: f64,
    /// Mode before.
    pub from: FlightMode,
    /// Mode after.
    pub to: FlightMode,
    /// What caused it.
    pub cause: TransitionCause,
}

/// What became of a command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum CommandOutcome {
    /// The mode changed.
    Accepted(Transition),
    /// The command has no effect in the current mode.
    Ignored,
    /// Take-off refused: own sensing is lost.
    Refused,
}

const EVENT_CAPACITY: usize = 8;

/// Mode changes since the last [`FlightStateMachine::take_events`] (fixed capacity, no heap).
#[derive(Clone, Copy, Debug)]
pub struct Events {
    buf: [Option<Transition>; EVENT_CAPACITY],
    next: usize,
    /// Transitions that did not fit (the oldest are kept).
    pub dropped: u32,
}

impl Iterator for Events {
    type Item = Transition;
    fn next(&mut self) -> Option<Transition> {
        let e = *self.buf.get(self.next)?;
        self.next += 1;
        e
    }
}

/// The low-level controller's mode logic. Call [`Self::tick`] every control step and
/// [`Self::command`] when a command arrives.
#[derive(Clone, Debug)]
pub struct FlightStateMachine {
    p: AutopilotConfig,
    mode: FlightMode,
    /// Current height setpoint (HOME ramp, WAITING hold, LANDING ramp) [m].
    z_d: f64,
    /// Latest estimated height given to `tick` [m].
    est_height: f64,
    /// Latest estimated height while sensing was fine [m].
    ok_height: f64,
    /// Time of the latest own measurement (NaN until the first tick) [s].
    last_ok_t: f64,
    sensing_lost: bool,
    /// Since when HOME has been within tolerance (NaN: not).
    home_since: f64,
    /// Emergency landing: motors go off at this time [s].
    emergency_end_t: f64,
    events: [Option<Transition>; EVENT_CAPACITY],
    n_events: usize,
    dropped: u32,
}

impl FlightStateMachine {
    /// A vehicle on the ground (DOWN) with sensing presumed fine.
    pub fn new(params: &AutopilotConfig) -> Self {
        Self {
            p: params.clone(),
            mode: FlightMode::Down,
            z_d: 0.0,
            est_height: 0.0,
            ok_height: 0.0,
            last_ok_t: f64::NAN,
            sensing_lost: false,
            home_since: f64::NAN,
            emergency_end_t: f64::NAN,
            events: [None; EVENT_CAPACITY],
            n_events: 0,
            dropped: 0,
        }
    }

    /// The current mode.
    #[inline]
    pub fn mode(&self) -> FlightMode {
        self.mode
    }

    /// Whether own sensing is currently considered lost.
    #[inline]
    pub fn sensing_lost(&self) -> bool {
        self.sensing_lost
    }

    /// Mode changes since the last call (from both `command` and `tick`), oldest first.
    pub fn take_events(&mut self) -> Events {
        let e = Events {
            buf: self.events,
            next: 0,
            dropped: self.dropped,
        };
        self.events = [None; EVENT_CAPACITY];
        self.n_events = 0;
        self.dropped = 0;
        e
    }

    fn go(&mut self, to: FlightMode, cause: TransitionCause, t_s: f64) -> Transition {
        let tr = Transition {
            t_s,
            from: self.mode,
            to,
            cause,
        };
        self.mode = to;
        if self.n_events < EVENT_CAPACITY {
            self.events[self.n_events] = Some(tr);
            self.n_events += 1;
        } else {
            self.dropped += 1;
        }
        tr
    }

    /// Applies a command at time `t_s` \[s\].
    pub fn command(&mut self, c: FlightCommand, t_s: f64) -> CommandOutcome {
        use FlightMode::*;
        let cause = TransitionCause::Command(c);
        let to = match (c, self.mode) {
            (FlightCommand::Takeoff, Down) if self.sensing_lost => return CommandOutcome::Refused,
            (FlightCommand::Takeoff, Down) => {
                // The climb ramp starts where the vehicle is.
                self.z_d = self.est_height.max(0.0);
                self.home_since = f64::NAN;
                Home
            }
            (FlightCommand::Operate, Home | Waiting) => Operating,
            (FlightCommand::Stop | FlightCommand::LeaderLost, Operating) => {
                self.z_d = self.est_height;
                Waiting
            }
            (FlightCommand::Land, Home) => Landing,
            (FlightCommand::Land, Waiting) => Landing,
            (FlightCommand::Land, Operating) => {
                self.z_d = self.est_height;
                Landing
            }
            _ => return CommandOutcome::Ignored,
        };
        CommandOutcome::Accepted(self.go(to, cause, t_s))
    }

    /// Advances the mode logic by one control step `dt` \[s\] at time `t_s` \[s\].
    /// `own_sensing_ok`: own height and velocity measurements arrived (within this step);
    /// `est_height_m`: the self-state estimate of the height \[m\].
    pub fn tick(
        &mut self,
        t_s: f64,
        own_sensing_ok: bool,
        est_height_m: f64,
        dt: f64,
    ) -> OuterSetpoint {
        use FlightMode::*;
        if self.last_ok_t.is_nan() {
            self.last_ok_t = t_s;
        }
        self.est_height = est_height_m;
        if own_sensing_ok {
            self.last_ok_t = t_s;
            self.sensing_lost = false;
            self.ok_height = est_height_m;
        } else if t_s - self.last_ok_t > self.p.sensing_timeout_s {
            self.sensing_lost = true;
        }
        if self.sensing_lost && matches!(self.mode, Home | Waiting | Operating | Landing) {
            // Expected touchdown from the last trusted height, plus a margin.
            self.emergency_end_t = t_s
                + self.ok_height.max(0.0) / self.p.emergency_land_rate_mps
                + self.p.emergency_margin_s;
            self.go(EmergencyLanding, TransitionCause::SensingLost, t_s);
        }
        match self.mode {
            Down => OuterSetpoint::MotorsOff,
            Home => {
                let h = self.p.takeoff_height_m;
                self.z_d = (self.z_d + self.p.climb_rate_mps * dt).min(h);
                if self.z_d >= h && (est_height_m - h).abs() <= self.p.home_tolerance_m {
                    if self.home_since.is_nan() {
                        self.home_since = t_s;
                    }
                    if t_s - self.home_since >= self.p.home_settle_s {
                        self.go(Waiting, TransitionCause::HomeReached, t_s);
                    }
                } else {
                    self.home_since = f64::NAN;
                }
                OuterSetpoint::Hold { z_d_m: self.z_d }
            }
            Waiting => OuterSetpoint::Hold { z_d_m: self.z_d },
            Operating => OuterSetpoint::Formation,
            Landing => {
                self.z_d = (self.z_d - self.p.land_rate_mps * dt).max(0.0);
                if self.z_d <= 0.0 && est_height_m < self.p.touchdown_height_m {
                    self.go(Down, TransitionCause::Touchdown, t_s);
                    OuterSetpoint::MotorsOff
                } else {
                    OuterSetpoint::Hold { z_d_m: self.z_d }
                }
            }
            EmergencyLanding => {
                if t_s >= self.emergency_end_t {
                    self.go(Down, TransitionCause::Touchdown, t_s);
                    OuterSetpoint::MotorsOff
                } else {
                    OuterSetpoint::Descend {
                        rate_mps: self.p.emergency_land_rate_mps,
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_follow_fig_6_3() {
        let ap = AutopilotConfig::default();
        let mut sm = FlightStateMachine::new(&ap);
        let dt = 0.025;
        assert_eq!(
            sm.command(FlightCommand::Operate, 0.0),
            CommandOutcome::Ignored
        );
        assert!(matches!(
            sm.command(FlightCommand::Takeoff, 0.0),
            CommandOutcome::Accepted(_)
        ));
        assert_eq!(sm.mode(), FlightMode::Home);
        // Perfect height tracking of the ramp: reaches WAITING after the climb and the settle.
        let mut t = 0.0;
        let mut z = 0.0;
        while sm.mode() == FlightMode::Home && t < 10.0 {
            t += dt;
            if let OuterSetpoint::Hold { z_d_m } = sm.tick(t, true, z, dt) {
                z = z_d_m;
            }
        }
        assert_eq!(sm.mode(), FlightMode::Waiting);
        let climb = ap.takeoff_height_m / ap.climb_rate_mps + ap.home_settle_s;
        assert!((t - climb).abs() < 3.0 * dt, "t = {t}");
        sm.command(FlightCommand::Operate, t);
        assert_eq!(sm.tick(t, true, z, dt), OuterSetpoint::Formation);
        sm.command(FlightCommand::LeaderLost, t);
        assert_eq!(sm.mode(), FlightMode::Waiting);
        sm.command(FlightCommand::LeaderBack, t);
        assert_eq!(sm.mode(), FlightMode::Waiting);
        sm.command(FlightCommand::Operate, t);
        sm.command(FlightCommand::Stop, t);
        assert_eq!(sm.mode(), FlightMode::Waiting);
        let events: Vec<_> = sm.take_events().map(|e| e.to).collect();
        use FlightMode::*;
        assert_eq!(
            events,
            [Home, Waiting, Operating, Waiting, Operating, Waiting]
        );
        assert_eq!(sm.take_events().count(), 0);
        sm.command(FlightCommand::Land, t);
        while sm.mode() == Landing && t < 20.0 {
            t += dt;
            if let OuterSetpoint::Hold { z_d_m } = sm.tick(t, true, z, dt) {
                z = z_d_m;
            }
        }
        assert_eq!(sm.mode(), Down);
        assert_eq!(sm.tick(t, true, 0.0, dt), OuterSetpoint::MotorsOff);
    }

    #[test]
    fn sensing_loss_forces_emergency_landing_and_blocks_takeoff() {
        let ap = AutopilotConfig::default();
        let mut sm = FlightStateMachine::new(&ap);
        let dt = 0.025;
        sm.command(FlightCommand::Takeoff, 0.0);
        let mut t = 0.0;
        for _ in 0..10 {
            t += dt;
            sm.tick(t, true, 0.5, dt);
        }
        sm.command(FlightCommand::Operate, t);
        let lost_at = t;
        while sm.mode() == FlightMode::Operating {
            t += dt;
            sm.tick(t, false, 0.5, dt);
        }
        assert_eq!(sm.mode(), FlightMode::EmergencyLanding);
        assert!(
            t - lost_at > ap.sensing_timeout_s && t - lost_at < ap.sensing_timeout_s + 2.0 * dt
        );
        // Sensing coming back does not cancel the emergency landing.
        t += dt;
        assert!(matches!(
            sm.tick(t, true, 0.5, dt),
            OuterSetpoint::Descend { .. }
        ));
        while sm.mode() == FlightMode::EmergencyLanding && t < 30.0 {
            t += dt;
            sm.tick(t, false, 0.0, dt);
        }
        assert_eq!(sm.mode(), FlightMode::Down);
        assert_eq!(
            sm.command(FlightCommand::Takeoff, t),
            CommandOutcome::Refused
        );
        t += dt;
        sm.tick(t, true, 0.0, dt);
        assert!(matches!(
            sm.command(FlightCommand::Takeoff, t),
            CommandOutcome::Accepted(_)
        ));
    }
}
