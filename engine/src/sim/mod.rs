//! The fixed-step, multi-rate simulation loop (docs/ARCHITECTURE.md §2, "One step").
//!
//! One call to [`Simulation::step`] advances one control period (1/`control_hz`), in this order:
//! 1. **snapshot**: the true states at the start of the period are what every sensor and the
//!    operator read until the physics moves them in step 6;
//! 2. **operator and steering**: due timeline events fire (`timeline`); the steering driver's
//!    command goes over the command link(s) (`steering`);
//! 3. **sensors**: relative sensors capture when due, into each observer's delay queue; each
//!    UAV's self sensors (and proximity sensors) sample its true state (`sensing`);
//! 4. **estimators**: self-state KF predict + update, neighbour tracker predict + the
//!    measurements whose delay has elapsed;
//! 5. **controllers**: safety triggers, state machine, formation law (Eqs 4.9–4.13 or 5.20), ψ_b,
//!    Eq 4.1 → attitude set-point (4–5: `Vehicle::onboard_step`, one UAV after another);
//! 6. **auto-pilot + integrate**: for each physics sub-step, relative sensors capture when due
//!    (from the states at that sub-step, before any vehicle moves), then every vehicle runs its
//!    inner attitude loop and is integrated;
//! 7. **advance time**: the period's sub-steps are counted; a non-finite or unbounded state ends
//!    the run.
//!
//! No vehicle reads another's current-step state except through the snapshot, so vehicle order
//! cannot change results. All randomness comes from per-(seed, vehicle, purpose) streams.
//! Construction is in `build`; test-only fault injection in `faults`, outside the step's work.

mod build;
#[cfg(test)]
mod contact_tests;
mod faults;
pub mod script;
mod sensing;
mod steering;
pub mod timeline;
pub mod vehicle;

pub use build::{advisories, resolve_auto};
pub use sensing::SensorSystem;

use crate::autopilot::FlightMode;
use crate::config::ScenarioConfig;
use crate::control::aperture::ApertureParams;
use crate::control::formation::{FormationGains, FormationSpec};
use crate::control::steering::SteeringMode;
use crate::control::steering::external::ExternalSystem;
use crate::dynamics::{self, QuadState, QuadrotorConfig};
use crate::issue::ConfigIssue;
use crate::math::tilt_fast;
use crate::sensors::{RelMeasurement, RelativeSensor};
use crate::spatial::SpatialGrid;
use crate::world::World;
use faults::FaultInjection;
use nalgebra::Vector3;
use sensing::SelfSensing;
use steering::Steering;
use timeline::Timeline;
use vehicle::{OnboardCtx, Vehicle};

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The state went non-finite (or absurdly large).
    #[error("state of UAV {vehicle} became non-finite or unbounded at t = {t_s:.3} s")]
    Diverged {
        /// Which UAV.
        vehicle: usize,
        /// When \[s\].
        t_s: f64,
    },
    /// The configuration cannot be simulated: every issue found, each naming its dotted key.
    #[error("invalid scenario: {}", join_issues(.0))]
    Config(Vec<ConfigIssue>),
}

/// The issues of [`SimError::Config`], one after another.
fn join_issues(v: &[ConfigIssue]) -> String {
    v.iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

/// The onset of one contact (an obstacle or another UAV) during the last control period, for the
/// metrics: the contact-speed histograms and the `crashes` column.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactOnset {
    /// When \[s\].
    pub t_s: f64,
    /// Which UAV.
    pub uav: usize,
    /// The other UAV, or `None` for an obstacle.
    pub other: Option<usize>,
    /// Impact speed: into the obstacle's surface, or the two UAVs' approach speed \[m/s\].
    pub speed_mps: f64,
}

/// A logged discrete event (mode changes, safety triggers, timeline commands).
#[derive(Clone, Debug, PartialEq)]
pub struct SimEvent {
    /// When \[s\].
    pub t_s: f64,
    /// Which UAV (usize::MAX for the whole formation).
    pub uav: usize,
    /// What happened.
    pub what: String,
}

/// A running simulation of one scenario and seed.
#[derive(Clone, Debug)]
pub struct Simulation {
    cfg: ScenarioConfig,
    spec: FormationSpec,
    gains: FormationGains,
    quad: QuadrotorConfig,
    /// `quad`'s quotients for steps of `dt_phys` (neither changes during a run).
    step_consts: dynamics::StepConsts,
    /// The true states (physics, sensors' measurement process, operator and metrics only).
    states: Vec<QuadState>,
    vehicles: Vec<Vehicle>,
    sensor: SensorSystem,
    physics_step: u64,
    substeps: u64,
    dt_phys: f64,
    dt_ctrl: f64,
    end_step: u64,
    /// The command script and its cursor.
    timeline: Timeline,
    /// The steering driver and command links (§5.2.2).
    steering: Steering,
    world: World,
    /// Hop groups from the front (formation.leader), MODEL §8.
    groups: Vec<usize>,
    /// Per UAV: the designed neighbours whose loss triggers the lost-leader hover.
    upstream: Vec<Vec<usize>>,
    /// Aperture control parameters (Eqs 5.20–5.21), with the sensor's FOV.
    aperture: ApertureParams,
    /// Per UAV: in contact with an obstacle at the last physics step.
    in_contact: Vec<bool>,
    /// Onsets of UAV–obstacle contact.
    obstacle_contacts: u64,
    /// Per UAV: crashed (`course.contact = "crash"`): motors off for good, not sensed.
    crashed: Vec<bool>,
    /// Crashes so far.
    crashes: u64,
    /// Contact onsets of the current control period (cleared at each step's start).
    onsets: Vec<ContactOnset>,
    /// UAV pairs (i < j) that may touch within the current period (solid UAV contacts): found
    /// through the spatial index at the period's start.
    pair_cand: Vec<(u32, u32)>,
    /// UAV pairs in contact at the last physics sub-step, sorted.
    pairs_touching: Vec<(u32, u32)>,
    /// The pairs in contact now (a buffer swapped with `pairs_touching`).
    pairs_now: Vec<(u32, u32)>,
    /// Onsets of UAV–UAV contact (solid UAV contacts only).
    uav_contacts: u64,
    /// The spatial index of the true positions (MODEL §0 positions; rebuilt whenever they
    /// change and are read): every pairwise query of a step goes through it.
    grid: SpatialGrid,
    meas_buf: Vec<RelMeasurement>,
    cand_buf: Vec<usize>,
    events: Vec<SimEvent>,
    /// Test-only faults the scenario asked for (`debug`), none in production runs.
    faults: Option<FaultInjection>,
}

impl Simulation {
    /// Simulated time \[s\].
    pub fn t_s(&self) -> f64 {
        self.physics_step as f64 * self.dt_phys
    }
    /// Whether the configured duration has been simulated.
    pub fn finished(&self) -> bool {
        self.physics_step >= self.end_step
    }
    /// Physics steps taken.
    pub fn physics_steps(&self) -> u64 {
        self.physics_step
    }
    /// Control period \[s\].
    pub fn dt_ctrl(&self) -> f64 {
        self.dt_ctrl
    }
    /// The resolved configuration.
    pub fn config(&self) -> &ScenarioConfig {
        &self.cfg
    }
    /// True states (for metrics and the series table only).
    pub fn states(&self) -> &[QuadState] {
        &self.states
    }
    /// The onboard stacks.
    pub fn vehicles(&self) -> &[Vehicle] {
        &self.vehicles
    }
    /// The desired geometry and graph.
    pub fn spec(&self) -> &FormationSpec {
        &self.spec
    }
    /// The relative sensor (diagnostics, e.g. the camera's last detections).
    pub fn sensor(&self) -> &SensorSystem {
        &self.sensor
    }
    /// The relative sensor (the characterisation harness drives it directly).
    pub fn sensor_mut(&mut self) -> &mut SensorSystem {
        &mut self.sensor
    }
    /// The arena.
    pub fn world(&self) -> &World {
        &self.world
    }
    /// Onsets of UAV–obstacle contact so far.
    pub fn obstacle_contacts(&self) -> u64 {
        self.obstacle_contacts
    }
    /// Onsets of UAV–UAV body contact so far (`course.uav_contact = "solid"` only; with `pass`
    /// the metrics count approaches instead).
    pub fn uav_contacts(&self) -> u64 {
        self.uav_contacts
    }
    /// Crashes so far (`course.contact = "crash"`).
    pub fn crashes(&self) -> u64 {
        self.crashes
    }
    /// Whether UAV `i` has crashed.
    pub fn crashed(&self, i: usize) -> bool {
        self.crashed[i]
    }
    /// The contact onsets of the last control period.
    pub fn contact_onsets(&self) -> &[ContactOnset] {
        &self.onsets
    }
    /// When the steering driver started (the timeline's first `steer`), if it has: the start of
    /// the thesis's manoeuvres (L10384), where the thesis-window M1 opens.
    pub fn steer_started_s(&self) -> Option<f64> {
        self.steering.first_started_s()
    }
    /// The course teleoperator's point on the course centreline at the formation's progress so
    /// far (the largest arc length reached, so it never goes back), when that driver runs.
    pub fn course_progress_point(&self) -> Option<nalgebra::Vector2<f64>> {
        self.steering.course_progress_point()
    }
    /// Per UAV: the designed neighbours its lost-leader trigger watches (leader-follower
    /// followers; empty otherwise).
    pub fn upstream(&self, i: usize) -> &[usize] {
        &self.upstream[i]
    }
    /// Discrete events so far.
    pub fn events(&self) -> &[SimEvent] {
        &self.events
    }
    /// Whether `i` can detect `j` in truth now (range, FOV, occlusion): for the break metric.
    /// Its occlusion tests visit the UAVs near the pair through the spatial index. A crashed UAV
    /// neither detects nor is detected.
    pub fn detectable(&self, i: usize, j: usize) -> bool {
        !self.crashed[i]
            && !self.crashed[j]
            && self.sensor.detectable(&self.states, &self.grid, i, j)
    }
    /// Calls `f(j)` for every UAV `j ≠ i` whose true position is within `radius_m` of UAV `i`'s
    /// (3-D), through the spatial index of the current states, so the work is that of the UAVs
    /// near `i` and never of the formation's size (for the metrics: collisions, ground truth).
    pub fn for_each_near(&self, i: usize, radius_m: f64, f: impl FnMut(usize)) {
        self.grid
            .for_each_within(&self.states[i].pos_w, radius_m, i, f);
    }

    /// Tests only: moves UAV `i` to `p` (at rest there) and re-indexes.
    #[cfg(test)]
    pub(crate) fn place(&mut self, i: usize, p: nalgebra::Vector3<f64>) {
        self.states[i].pos_w = p;
        self.states[i].vel_w = nalgebra::Vector3::zeros();
        self.reindex();
    }

    /// Tests only: moves UAV `i` to `p` with velocity `v` and re-indexes.
    #[cfg(test)]
    pub(crate) fn place_moving(
        &mut self,
        i: usize,
        p: nalgebra::Vector3<f64>,
        v: nalgebra::Vector3<f64>,
    ) {
        self.states[i].pos_w = p;
        self.states[i].vel_w = v;
        self.reindex();
    }

    /// The spatial index of the current true positions (diagnostics: the work of a query).
    pub fn index(&self) -> &SpatialGrid {
        &self.grid
    }

    /// Whether every UAV is OPERATING.
    pub fn all_operating(&self) -> bool {
        all_operating(&self.vehicles)
    }
    /// Whether every UAV has been OPERATING at some point (a safety trigger may have sent it
    /// back to WAITING since): formation flight has begun, so the metrics window opens.
    pub fn all_have_operated(&self) -> bool {
        self.vehicles.iter().all(|v| v.has_operated)
    }

    /// Whether every UAV has an active track of every one of its designed neighbours (the
    /// `all_tracked` timeline condition: the operator reads it over telemetry; §7.2.1, L9860:
    /// "the proposed algorithm would only run after all UAVs" could observe all their neighbours).
    pub fn all_tracked(&self) -> bool {
        all_tracked(&self.vehicles, &self.spec)
    }

    /// The instantaneous M1 of the true states: max over designed edges of |e_ij − e_ij,d|.
    pub fn true_m1(&self) -> f64 {
        true_m1(&self.states, &self.spec)
    }

    /// The external system's estimate (centre, velocity, heading), when it runs.
    pub fn external_estimate(&self) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
        self.steering.external().map(|e| e.estimate())
    }

    /// What the steering layer last commanded the formation (§5.2.2), before the command link(s):
    /// (horizontal speed \[m/s\], turn rate \[rad/s\]) — the virtual structure's broadcast
    /// (|(u_vfx, u_vfy)|, u_wfz), or leader-follower's leader `vgoto`. Read-only, for metrics.
    pub fn formation_command(&self) -> (f64, f64) {
        self.steering.commanded()
    }

    /// The closed-loop random-points teleoperator's points, relative to where the leader was
    /// when it started (§7.2.1's "random positions"), when that driver runs. Read-only: the
    /// analysis places the leader's pauses from them (a dataset holds no event log).
    pub fn leader_points(&self) -> Option<&[nalgebra::Vector2<f64>]> {
        self.steering.leader_points()
    }

    /// The external system, when it runs.
    pub fn external(&self) -> Option<&ExternalSystem> {
        self.steering.external()
    }

    /// Advances one control period, in the step order of the module doc.
    pub fn step(&mut self) -> Result<(), SimError> {
        let t = self.t_s();
        if let Some(f) = &self.faults {
            f.inject(t, &mut self.states);
            self.reindex();
        }
        self.onsets.clear();
        // 1: `self.states` is the snapshot until `fly_period`.
        self.apply_timeline(t);
        self.steer(t);
        if self.physics_step.is_multiple_of(self.sensor.period_steps()) {
            self.capture(t);
        }
        self.onboard(t);
        self.fly_period();
        // The index of the period's final states: the next step's first capture and every
        // query between steps (the metrics) read it.
        self.reindex();
        self.check_bounded()
    }

    /// Step 2's steering layer: the driver's command through the link(s) to the UAVs.
    fn steer(&mut self, t: f64) {
        self.steering.steer(
            t,
            self.dt_ctrl,
            &self.states,
            &self.spec,
            &mut self.vehicles,
            &mut self.events,
        );
    }

    /// Steps 3 (self sensors) to 5 for every UAV: its self sensors sample the snapshot, then its
    /// onboard pipeline (estimators, controllers) sets the attitude command the auto-pilot holds.
    fn onboard(&mut self, t: f64) {
        let cfg = &self.cfg;
        let sensing = SelfSensing {
            params: &cfg.self_sensors,
            avoidance: &cfg.control.avoidance,
            world: &self.world,
            body_radius_m: cfg.course.body_radius_m,
        };
        let ctx = OnboardCtx {
            t,
            dt: self.dt_ctrl,
            spec: &self.spec,
            gains: &self.gains,
            aperture: &self.aperture,
            fov_constraints: cfg.control.fov_constraints,
            quad: &self.quad,
            autopilot: &cfg.autopilot,
            sensor_delay_s: self.sensor.delay_s(),
            leader_follower: cfg.steering.mode == SteeringMode::LeaderFollower,
            hierarchy: cfg.steering.hierarchy,
            centre_estimate: cfg.steering.centre_estimate,
            rotation_compensation: cfg.steering.rotation_compensation,
            normalise_axis: cfg.steering.normalise_axis,
            groups: &self.groups,
            upstream: &self.upstream,
            lost_leader_any: cfg.steering.lost_leader_trigger
                == crate::control::steering::LostLeaderTrigger::Any,
        };
        for ((v, st), &crashed) in self
            .vehicles
            .iter_mut()
            .zip(&self.states)
            .zip(&self.crashed)
        {
            if crashed {
                // A crashed UAV's motors stay off: nothing onboard runs any more.
                v.motors_off = true;
                continue;
            }
            let input = sensing.measure(st, v.ahrs_bias, &mut v.rng_self, t);
            v.cmd = v.onboard_step(&input, &ctx, &mut self.events);
        }
    }

    /// Step 6: the period's physics sub-steps, each with its relative capture when due (the
    /// first sub-step's was taken in step 3).
    fn fly_period(&mut self) {
        if self.cfg.course.uav_contact == crate::world::UavContact::Solid {
            self.find_pair_candidates();
        }
        let period = self.sensor.period_steps();
        for s in 0..self.substeps {
            let k = self.physics_step;
            let tk = k as f64 * self.dt_phys;
            if s > 0 && k.is_multiple_of(period) {
                self.reindex();
                self.capture(tk);
            }
            self.physics_substep(tk);
            self.physics_step += 1;
        }
    }

    /// One physics sub-step at `tk`: every vehicle's inner attitude loop (on its AHRS's biased
    /// attitude), held propeller noise, rigid-body integration and obstacle contact.
    fn physics_substep(&mut self, tk: f64) {
        let zero = Vector3::zeros();
        for (i, st) in self.states.iter_mut().enumerate() {
            let v = &mut self.vehicles[i];
            let omega = if v.motors_off {
                [0.0; 4]
            } else {
                let (phi, theta) = tilt_fast(&st.q_wb);
                v.autopilot.inner_step(
                    &v.cmd,
                    phi + v.ahrs_bias[0],
                    theta + v.ahrs_bias[1],
                    &st.omega_b,
                )
            };
            let f = v.prop_noise.factors(tk, &mut v.rng_thrust);
            dynamics::step_with(&self.quad, &self.step_consts, st, &omega, &f, &zero);
            if !self.world.is_empty() {
                let c = self.world.resolve_contact(
                    &mut st.pos_w,
                    &mut st.vel_w,
                    self.cfg.course.body_radius_m,
                );
                // A crashed UAV still lies against what it hit, but its contacts no longer count.
                if let (Some(speed), false) = (c, self.crashed[i]) {
                    if !self.in_contact[i] {
                        self.obstacle_contacts += 1;
                        self.onsets.push(ContactOnset {
                            t_s: tk,
                            uav: i,
                            other: None,
                            speed_mps: speed,
                        });
                    }
                    if self.cfg.course.contact == crate::world::ContactModel::Crash
                        && speed > self.cfg.course.crash_speed_mps
                    {
                        crash(
                            &mut self.crashed,
                            &mut self.crashes,
                            &mut self.events,
                            i,
                            tk,
                        );
                    }
                }
                self.in_contact[i] = c.is_some();
            }
        }
        if self.cfg.course.uav_contact == crate::world::UavContact::Solid {
            self.resolve_uav_contacts(tk);
        }
    }

    /// The UAV pairs that can touch before the period ends, from the spatial index of the
    /// period's first states: two UAVs closer than two body radii plus the distance both can
    /// close in one period at the fastest current speed (doubled for what they can still
    /// accelerate) [chosen margin; exact for any pair that does not more than double its speed
    /// within one control period]. Bounded by the index: each UAV visits only the UAVs near it.
    fn find_pair_candidates(&mut self) {
        let vmax = self
            .states
            .iter()
            .map(|s| s.vel_w.norm())
            .fold(0.0, f64::max);
        let reach = 2.0 * self.cfg.course.body_radius_m + 4.0 * vmax * self.dt_ctrl + 0.05;
        self.pair_cand.clear();
        for i in 0..self.states.len() {
            let cand = &mut self.pair_cand;
            self.grid
                .for_each_within(&self.states[i].pos_w, reach, i, |j| {
                    if j > i {
                        cand.push((i as u32, j as u32));
                    }
                });
        }
        self.pair_cand.sort_unstable();
    }

    /// Solid UAV–UAV contact (`course.uav_contact = "solid"`), after a sub-step's integration:
    /// two body spheres that overlap are pushed apart along the line of their centres, half each,
    /// and their approaching relative velocity is removed (perfectly inelastic, equal masses);
    /// the approach speed is the impact speed of both, and under `contact = "crash"` above
    /// `crash_speed_mps` both crash [chosen: a rotor strike between two UAVs breaks both].
    /// Pairs in ascending order, so the result never depends on thread count or vehicle order.
    fn resolve_uav_contacts(&mut self, tk: f64) {
        let r2 = 2.0 * self.cfg.course.body_radius_m;
        self.pairs_now.clear();
        for k in 0..self.pair_cand.len() {
            let (a, b) = self.pair_cand[k];
            let (i, j) = (a as usize, b as usize);
            let d = self.states[j].pos_w - self.states[i].pos_w;
            let dist = d.norm();
            if dist >= r2 {
                continue;
            }
            let n = if dist > 1e-9 { d / dist } else { Vector3::x() };
            let push = 0.5 * (r2 - dist);
            self.states[i].pos_w -= n * push;
            self.states[j].pos_w += n * push;
            let vn = (self.states[j].vel_w - self.states[i].vel_w).dot(&n);
            if vn < 0.0 {
                self.states[i].vel_w += n * (0.5 * vn);
                self.states[j].vel_w -= n * (0.5 * vn);
            }
            let speed = (-vn).max(0.0);
            self.pairs_now.push((a, b));
            if self.pairs_touching.binary_search(&(a, b)).is_err()
                && !(self.crashed[i] && self.crashed[j])
            {
                self.uav_contacts += 1;
                for (u, o) in [(i, j), (j, i)] {
                    self.onsets.push(ContactOnset {
                        t_s: tk,
                        uav: u,
                        other: Some(o),
                        speed_mps: speed,
                    });
                }
            }
            if self.cfg.course.contact == crate::world::ContactModel::Crash
                && speed > self.cfg.course.crash_speed_mps
            {
                for u in [i, j] {
                    crash(
                        &mut self.crashed,
                        &mut self.crashes,
                        &mut self.events,
                        u,
                        tk,
                    );
                }
            }
        }
        std::mem::swap(&mut self.pairs_touching, &mut self.pairs_now);
    }

    /// Step 7: a non-finite or unbounded true state ends the run.
    fn check_bounded(&self) -> Result<(), SimError> {
        for (i, st) in self.states.iter().enumerate() {
            if !st.is_finite() || st.pos_w.norm_squared() > 1e10 {
                return Err(SimError::Diverged {
                    vehicle: i,
                    t_s: self.t_s(),
                });
            }
        }
        Ok(())
    }
}

/// UAV `i` crashes at `t` (once): its motors stop for good (the onboard stack no longer runs),
/// it falls and stays where it lands, and its relative sensing is off — it is no longer sensed
/// as flying, so its neighbours lose it (docs/MODEL.md §9 "Contacts").
fn crash(crashed: &mut [bool], crashes: &mut u64, events: &mut Vec<SimEvent>, i: usize, t: f64) {
    if !crashed[i] {
        crashed[i] = true;
        *crashes += 1;
        events.push(SimEvent {
            t_s: t,
            uav: i,
            what: "crash".into(),
        });
    }
}

/// Whether every UAV is OPERATING.
fn all_operating(vehicles: &[Vehicle]) -> bool {
    vehicles
        .iter()
        .all(|v| v.fsm.mode() == FlightMode::Operating)
}

/// Whether every UAV tracks every one of its designed neighbours.
fn all_tracked(vehicles: &[Vehicle], spec: &FormationSpec) -> bool {
    vehicles
        .iter()
        .zip(&spec.neighbours)
        .all(|(v, nb)| nb.iter().all(|&j| v.tracker.is_tracked(j)))
}

/// Max over designed edges of |e_ij − e_ij,d| for the states `s`.
fn true_m1(s: &[QuadState], spec: &FormationSpec) -> f64 {
    spec.edges()
        .map(|(i, j)| ((s[j].pos_w - s[i].pos_w).xy().norm() - spec.desired_range(i, j)).abs())
        .fold(0.0, f64::max)
}
