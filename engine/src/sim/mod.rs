//! The fixed-step, multi-rate simulation loop (STYLE.md "One fixed, documented step order").
//!
//! One call to [`Simulation::step`] advances one control period (1/`control_hz`):
//! 1. **freeze**: the true states at the start of the period are the snapshot every sensor reads;
//! 2. **sensors**: self sensors and (when due) relative sensors measure from the snapshot; relative
//!    measurements enter each observer's delay queue;
//! 3. **estimators**: self-state KF predict + update, neighbour tracker predict + the measurements
//!    whose delay has elapsed;
//! 4. **controllers**: state machine, formation law (Eqs 4.9–4.13), ψ_b, Eq 4.1 → attitude set-point;
//! 5. **auto-pilot + integrate**: for each physics sub-step, relative sensors capture when due
//!    (from the states at that sub-step, before any vehicle moves), then every vehicle runs its
//!    inner attitude loop and is integrated.
//!
//! No vehicle reads another's current-step state except through the snapshot, so vehicle order
//! cannot change results. All randomness comes from per-(seed, vehicle, purpose) streams.

pub mod bench;
pub mod vehicle;

use crate::autopilot::{
    AttitudeCommand, Autopilot, FlightCommand, FlightMode, FlightStateMachine, OuterSetpoint,
    accel_to_attitude, descend_accel, hold_accel,
};
use crate::config::{
    BiasMode, Command, Condition, Driver, ScenarioConfig, SensorKind, StartKind, SteeringMode,
};
use crate::control::aperture::{ApertureParams, ApertureTerm, fov_law};
use crate::control::avoidance::repulsion;
use crate::control::formation::{
    FormationCommand, FormationGains, FormationSpec, NeighbourEstimate, OwnEstimate, baseline_law,
};
use crate::control::steering::external::ExternalSystem;
use crate::control::steering::external::estimator::{noisy_centre, watched_heading};
use crate::control::steering::external::link::CommandLink;
use crate::control::steering::external::teleop::{PointsEvent, PointsTeleop, Teleop};
use crate::control::steering::leader_follower::{apply_hierarchical_weights, hop_groups, upstream};
use crate::control::steering::virtual_structure::{VsCommand, VsInterpretation, interpret_full};
use crate::dynamics::{self, PropellerNoise, QuadState, QuadrotorParams};
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::issue::ConfigIssue;
use crate::math::{rot2, tilt_fast, wrap_pi, yaw};
use crate::rng::ChaCha8Rng;
use crate::rng::{Purpose, stream, world_stream};
use crate::sensors::camera::CameraSystem;
use crate::sensors::ideal::IdealSensor;
use crate::sensors::ir::IrSensor;
use crate::sensors::self_sensors::measure_self;
use crate::sensors::{RelMeasurement, RelativeSensor};
use crate::world::World;
use nalgebra::{Vector2, Vector3};
use rand::RngExt;
use vehicle::Vehicle;

/// The relative sensor of a run, selected by `sensor.kind` (closed set, STYLE.md).
#[derive(Clone, Debug)]
pub enum SensorSystem {
    /// Truth + Gaussian noise.
    Ideal(IdealSensor),
    /// The infrared RSS system (§5.1.2).
    Ir(Box<IrSensor>),
    /// Camera and LED markers (§5.1.1).
    Camera(Box<CameraSystem>),
}

/// Dispatch over the closed set of sensors (each new sensor adds one arm per method).
impl RelativeSensor for SensorSystem {
    fn detectable(&self, states: &[QuadState], i: usize, j: usize) -> bool {
        match self {
            SensorSystem::Ideal(s) => s.detectable(states, i, j),
            SensorSystem::Ir(s) => s.detectable(states, i, j),
            SensorSystem::Camera(s) => s.detectable(states, i, j),
        }
    }
    fn period_steps(&self) -> u64 {
        match self {
            SensorSystem::Ideal(s) => s.period_steps(),
            SensorSystem::Ir(s) => s.period_steps(),
            SensorSystem::Camera(s) => s.period_steps(),
        }
    }
    fn max_range_m(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.max_range_m(),
            SensorSystem::Ir(s) => s.max_range_m(),
            SensorSystem::Camera(s) => s.max_range_m(),
        }
    }
    fn delay_s(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.delay_s(),
            SensorSystem::Ir(s) => s.delay_s(),
            SensorSystem::Camera(s) => s.delay_s(),
        }
    }
    fn measure<R: rand::Rng>(
        &mut self,
        states: &[QuadState],
        i: usize,
        candidates: &[usize],
        t_s: f64,
        rng: &mut R,
        out: &mut Vec<RelMeasurement>,
    ) {
        match self {
            SensorSystem::Ideal(s) => s.measure(states, i, candidates, t_s, rng, out),
            SensorSystem::Ir(s) => s.measure(states, i, candidates, t_s, rng, out),
            SensorSystem::Camera(s) => s.measure(states, i, candidates, t_s, rng, out),
        }
    }
}

/// Why a run stopped early.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The state went non-finite (or absurdly large).
    #[error("state of UAV {vehicle} became non-finite or unbounded at t = {t_s:.3} s")]
    Diverged {
        /// Which UAV.
        vehicle: usize,
        /// When [s].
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

/// A logged discrete event (mode changes, safety triggers, timeline commands).
#[derive(Clone, Debug, PartialEq)]
pub struct SimEvent {
    /// When [s].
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
    quad: QuadrotorParams,
    /// `quad`'s quotients for steps of `dt_phys` (neither changes during a run).
    step_consts: dynamics::StepConsts,
    states: Vec<QuadState>,
    motors_off: Vec<bool>,
    vehicles: Vec<Vehicle>,
    sensor: SensorSystem,
    physics_step: u64,
    substeps: u64,
    dt_phys: f64,
    dt_ctrl: f64,
    end_step: u64,
    timeline: Vec<crate::config::TimelineEvent>,
    next_event: usize,
    last_event_t: f64,
    converged_since: Option<f64>,
    /// The broadcast formation motion command (u_vfx, u_vfy, u_zf, u_wfz) of `fgoto`.
    fgoto: [f64; 4],
    world: World,
    /// Hop groups from the front (formation.leader), MODEL §8.
    groups: Vec<usize>,
    /// Per UAV: the designed neighbours whose loss triggers the lost-leader hover.
    upstream: Vec<Vec<usize>>,
    /// Aperture control parameters (Eqs 5.20–5.21), with the sensor's FOV.
    aperture: ApertureParams,
    /// Steering: when the driver started (the `steer` command).
    steer_t0: Option<f64>,
    /// Steering: the external system (driver = external).
    external: Option<ExternalSystem>,
    /// Steering: the teleoperator script (driver = teleop | random_points).
    teleop: Option<Teleop>,
    /// Steering: the closed-loop random-points teleoperator (leader-follower).
    points: Option<PointsTeleop>,
    /// Command links: one per UAV (virtual structure) or the leader's (leader-follower).
    links_vs: Vec<CommandLink<VsCommand>>,
    link_leader: CommandLink<(Vector3<f64>, f64)>,
    rng_links: Vec<ChaCha8Rng>,
    rng_ext: ChaCha8Rng,
    /// Per UAV: in contact with an obstacle at the last physics step.
    in_contact: Vec<bool>,
    /// Onsets of UAV–obstacle contact.
    obstacle_contacts: u64,
    meas_buf: Vec<RelMeasurement>,
    cand_buf: Vec<usize>,
    events: Vec<SimEvent>,
}

impl Simulation {
    /// Builds the run: places the UAVs on the ground (world stream), draws their ψ_b, and sets up
    /// every onboard stack. The config must have passed [`ScenarioConfig::validate`].
    pub fn new(cfg: &ScenarioConfig, seed: u64) -> Result<Self, SimError> {
        cfg.validate().map_err(SimError::Config)?;
        let n = cfg.formation.n_uav;
        let spec = FormationSpec::from_config(&cfg.formation);
        let quad = cfg.vehicle.clone();
        let sensor = match cfg.sensor.kind {
            SensorKind::Ideal => SensorSystem::Ideal(
                IdealSensor::new(
                    &cfg.sensor.ideal,
                    cfg.sensor.max_range_m,
                    cfg.sim.physics_hz,
                )
                .with_world(World::for_course(&cfg.course, seed)),
            ),
            SensorKind::Ir => SensorSystem::Ir(Box::new(
                IrSensor::new(
                    &cfg.sensor.ir,
                    cfg.sensor.max_range_m,
                    cfg.sim.physics_hz,
                    &cfg.vehicle,
                    n,
                )
                .with_world(World::for_course(&cfg.course, seed))
                // Only designed neighbours' poses are tracked (`capture`): the others'
                // pose extraction would be discarded.
                .with_consumers(spec.neighbours.clone())
                .with_seed(seed),
            )),
            SensorKind::Camera => SensorSystem::Camera(Box::new(
                CameraSystem::new(
                    &cfg.sensor.camera,
                    cfg.sensor.max_range_m,
                    cfg.vehicle.arm_m,
                    n,
                    cfg.sim.physics_hz,
                )
                .with_world(World::for_course(&cfg.course, seed)),
            )),
        };
        let mut world = world_stream(seed);
        let mut states = Vec::with_capacity(n);
        for i in 0..n {
            let p = spec.pos_f[i];
            let (mut dx, mut dy, mut dpsi) = (0.0, 0.0, 0.0);
            // Draw the offsets even for `formation` starts so the world stream stays aligned.
            let u: [f64; 3] = std::array::from_fn(|_| world.random_range(-1.0..1.0));
            if cfg.formation.start == StartKind::Random {
                dx = u[0] * cfg.formation.start_spread_m;
                dy = u[1] * cfg.formation.start_spread_m;
                dpsi = u[2] * cfg.formation.start_yaw_spread_deg.to_radians();
            }
            states.push(QuadState::at_rest(
                Vector3::new(p.x + dx, p.y + dy, 0.0),
                spec.yaw_f[i] + dpsi,
            ));
        }
        let substeps = (cfg.sim.physics_hz / cfg.sim.control_hz) as u64;
        let dt_phys = 1.0 / cfg.sim.physics_hz as f64;
        let vehicles = (0..n)
            .map(|i| {
                let id = i as u32;
                let mut rb = stream(seed, id, Purpose::Bias);
                let psi_b_mag = cfg.uncertainty.psi_b_deg.to_radians();
                let sign_draw: f64 = rb.random_range(-1.0..1.0);
                let psi_b = match cfg.uncertainty.psi_b_mode {
                    BiasMode::RandomSign => psi_b_mag * sign_draw.signum(),
                    BiasMode::Uniform => psi_b_mag * sign_draw,
                };
                let mut ra = stream(seed, id, Purpose::Ahrs);
                let ahrs_std = cfg.uncertainty.ahrs_bias_std_deg.to_radians();
                let ahrs_bias = [
                    ahrs_std * ra.sample::<f64, _>(rand_distr::StandardNormal),
                    ahrs_std * ra.sample::<f64, _>(rand_distr::StandardNormal),
                ];
                Vehicle {
                    id: i,
                    autopilot: Autopilot::new(&cfg.autopilot, &quad),
                    fsm: FlightStateMachine::new(&cfg.autopilot),
                    self_est: SelfStateEstimator::new(&cfg.estimation.self_state, 0.0),
                    tracker: NeighbourTracker::new(&cfg.estimation.tracker, n),
                    last_self: None,
                    cmd: AttitudeCommand {
                        thrust_n: 0.0,
                        phi_d: 0.0,
                        theta_d: 0.0,
                        yaw_rate_d: 0.0,
                    },
                    formation_cmd: FormationCommand::default(),
                    vgoto_l: Vector3::zeros(),
                    vgoto_yaw_rate: 0.0,
                    psi_b,
                    ahrs_bias,
                    // 150 ms of deliveries (three camera frames) of every neighbour, plus the
                    // ID-less markers a camera may report (≤ MAX_SLOTS per frame).
                    inbox: Vec::with_capacity(
                        4 * n + 3 * crate::sensors::camera::extraction::MAX_SLOTS,
                    ),
                    nbr_buf: Vec::with_capacity(n),
                    leader_lost: false,
                    upstream_seen: false,
                    formation_on: false,
                    has_operated: false,
                    was_tracked: vec![false; spec.neighbours[i].len()],
                    vs_cmd: VsCommand::hold(cfg.formation.height_m),
                    vs_interp: VsInterpretation::default(),
                    aperture: ApertureTerm::default(),
                    z_cmd_m: cfg.formation.height_m,
                    delivered: 0,
                    prop_noise: PropellerNoise::new(
                        cfg.uncertainty.thrust_noise,
                        cfg.uncertainty.thrust_noise_hold_s,
                    ),
                    rng_thrust: stream(seed, id, Purpose::ThrustNoise),
                    rng_self: stream(seed, id, Purpose::SelfSensors),
                    rng_rel: stream(seed, id, Purpose::RelativeSensor),
                }
            })
            .collect();
        let timeline = cfg.timeline.clone();
        let groups = hop_groups(&spec, spec.leader);
        let lf = cfg.steering.mode == SteeringMode::LeaderFollower;
        let upstream: Vec<Vec<usize>> = (0..n)
            .map(|i| {
                // MODEL §8 / issue 6 scope 2: with or without the §7.2.4 hierarchy, a follower's
                // "leader" for the lost-leader trigger is its upstream group, its designed
                // neighbours one hop nearer the leader (the leader itself for its neighbours).
                // Without this a UAV two hops away (UAV 4 of Fig 7.13a) could never trigger.
                if !lf || i == spec.leader {
                    Vec::new()
                } else {
                    upstream(&spec, &groups, i)
                }
            })
            .collect();
        // The aperture law works with the relative sensor's horizontal FOV.
        let hfov_deg = match cfg.sensor.kind {
            SensorKind::Ideal => cfg.sensor.ideal.hfov_deg.unwrap_or(360.0),
            SensorKind::Camera => cfg.sensor.camera.resolved_hfov_deg(),
            SensorKind::Ir => 360.0,
        };
        let aperture = ApertureParams {
            k_alpha: cfg.control.k_alpha,
            k_perp: cfg.control.k_perp,
            hfov_deg,
            sensor_dir_deg: 0.0,
        };
        let st = &cfg.steering;
        let external = match (st.driver, st.mode) {
            (Driver::External, SteeringMode::VirtualStructure) => {
                Some(ExternalSystem::new(&st.external, st.goals.clone()))
            }
            (Driver::External, SteeringMode::LeaderFollower) => {
                let l = spec.leader;
                Some(ExternalSystem::new_leader(
                    &st.external,
                    st.goals.clone(),
                    spec.pos_f[l],
                    spec.yaw_f[l],
                ))
            }
            _ => None,
        };
        let mut points = None;
        let teleop = match st.driver {
            Driver::Teleop => {
                let leader_script = lf && !st.leader_full_script && !st.teleop_leader.is_empty();
                Some(Teleop::new(if leader_script {
                    st.teleop_leader.clone()
                } else {
                    st.teleop.clone()
                }))
            }
            Driver::RandomPoints => {
                let r = &st.random_points;
                let (tp, pts) = Teleop::random_points(
                    &mut world,
                    r.n,
                    r.half_extent_m,
                    r.speed_mps,
                    0.0,
                    r.pause_s,
                );
                if lf && r.closed_loop {
                    points = Some(PointsTeleop::new(pts, r.speed_mps, r.pause_s, r.tol_m));
                    None
                } else {
                    Some(tp)
                }
            }
            _ => None,
        };
        Ok(Self {
            gains: FormationGains::from_config(&cfg.control),
            cfg: cfg.clone(),
            spec,
            step_consts: dynamics::StepConsts::new(&quad, dt_phys),
            quad,
            motors_off: vec![true; n],
            states,
            vehicles,
            sensor,
            physics_step: 0,
            substeps,
            dt_phys,
            dt_ctrl: dt_phys * substeps as f64,
            end_step: (cfg.sim.duration_s * cfg.sim.physics_hz as f64).round() as u64,
            timeline,
            next_event: 0,
            last_event_t: 0.0,
            converged_since: None,
            fgoto: [0.0, 0.0, cfg.formation.height_m, 0.0],
            world: World::for_course(&cfg.course, seed),
            groups,
            upstream,
            aperture,
            steer_t0: None,
            external,
            teleop,
            points,
            links_vs: (0..n)
                .map(|_| CommandLink::new(&cfg.steering.link))
                .collect(),
            link_leader: CommandLink::new(&cfg.steering.link),
            rng_links: (0..n)
                .map(|i| stream(seed, i as u32, Purpose::Steering))
                .collect(),
            rng_ext: stream(seed, crate::rng::WORLD, Purpose::Steering),
            in_contact: vec![false; n],
            obstacle_contacts: 0,
            meas_buf: Vec::with_capacity(n),
            cand_buf: Vec::with_capacity(n),
            events: Vec::new(),
        })
    }

    /// Simulated time [s].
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
    /// Control period [s].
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
    /// Discrete events so far.
    pub fn events(&self) -> &[SimEvent] {
        &self.events
    }
    /// Whether `i` can detect `j` in truth now (range, FOV, occlusion): for the break metric.
    pub fn detectable(&self, i: usize, j: usize) -> bool {
        self.sensor.detectable(&self.states, i, j)
    }
    /// Whether every UAV is OPERATING.
    pub fn all_operating(&self) -> bool {
        self.vehicles
            .iter()
            .all(|v| v.fsm.mode() == FlightMode::Operating)
    }
    /// Whether every UAV has been OPERATING at some point (a safety trigger may have sent it
    /// back to WAITING since): formation flight has begun, so the metrics window opens.
    pub fn all_have_operated(&self) -> bool {
        self.vehicles.iter().all(|v| v.has_operated)
    }

    /// Whether the timeline's `converged` condition holds now (the operator's view: truth).
    fn converged_for(&mut self, t: f64) -> bool {
        let m = &self.cfg.metrics;
        let ok = self.all_operating() && self.true_m1() < m.converged_m1_m;
        if !ok {
            self.converged_since = None;
            return false;
        }
        let since = *self.converged_since.get_or_insert(t);
        t - since >= m.converged_hold_s - 1e-9
    }

    /// Whether every UAV has an active track of every one of its designed neighbours (the
    /// `all_tracked` timeline condition: the operator reads it over telemetry; §7.2.1, L9860:
    /// "the proposed algorithm would only run after all UAVs" could observe all their neighbours).
    pub fn all_tracked(&self) -> bool {
        self.vehicles
            .iter()
            .zip(&self.spec.neighbours)
            .all(|(v, nb)| nb.iter().all(|&j| v.tracker.is_tracked(j)))
    }

    /// The instantaneous M1 of the true states: max over designed edges of |e_ij − e_ij,d|.
    pub fn true_m1(&self) -> f64 {
        let s = &self.states;
        self.spec
            .edges()
            .map(|(i, j)| {
                ((s[j].pos_w - s[i].pos_w).xy().norm() - self.spec.desired_range(i, j)).abs()
            })
            .fold(0.0, f64::max)
    }

    /// Fires the due timeline events, in script order.
    fn apply_timeline(&mut self, t: f64) {
        // The convergence clock runs whenever the next event waits for it.
        while self.next_event < self.timeline.len() {
            let ev = self.timeline[self.next_event].clone();
            if t + 1e-9 < ev.t_s || t + 1e-9 < self.last_event_t + ev.delay_s {
                return;
            }
            if let Some(c) = ev.when {
                match c {
                    Condition::Converged => {
                        if !self.converged_for(t) {
                            return;
                        }
                    }
                    Condition::AllTracked => {
                        if !self.all_tracked() {
                            return;
                        }
                    }
                }
            }
            self.next_event += 1;
            self.last_event_t = t;
            self.converged_since = None;
            let targets: Vec<usize> = match (ev.command, ev.uav) {
                (_, Some(u)) => vec![u],
                (Command::Vgoto, None) => vec![self.spec.leader],
                (_, None) => (0..self.vehicles.len()).collect(),
            };
            if ev.command == Command::Fgoto {
                self.fgoto = [
                    ev.v_mps[0],
                    ev.v_mps[1],
                    ev.z_m.unwrap_or(self.spec.height_m),
                    ev.yaw_rate_dps.to_radians(),
                ];
            }
            if ev.command == Command::Steer {
                self.steer_t0 = Some(t);
            }
            if ev.command == Command::FormationConfig {
                self.fgoto = [0.0, 0.0, self.spec.height_m, 0.0];
            }
            for u in targets {
                let v = &mut self.vehicles[u];
                match ev.command {
                    Command::FormationConfig => {
                        v.vgoto_l = Vector3::zeros();
                        v.vgoto_yaw_rate = 0.0;
                        v.z_cmd_m = self.spec.height_m;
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
                    Command::Fgoto => {}
                    Command::Steer => {}
                }
                self.events.push(SimEvent {
                    t_s: t,
                    uav: u,
                    what: format!("{:?}", ev.command).to_lowercase(),
                });
            }
        }
    }

    /// Relative-sensor capture by every observer from the current true states.
    fn capture(&mut self, t: f64) {
        let n = self.states.len();
        let sensor = &mut self.sensor;
        let r2 = sensor.max_range_m().powi(2);
        for i in 0..n {
            // Neighbour work bounded by the sensing range: only UAVs within range are candidates.
            self.cand_buf.clear();
            let pi = self.states[i].pos_w;
            for j in 0..n {
                if j != i && (self.states[j].pos_w - pi).norm_squared() <= r2 {
                    self.cand_buf.push(j);
                }
            }
            self.meas_buf.clear();
            let v = &mut self.vehicles[i];
            sensor.measure(
                &self.states,
                i,
                &self.cand_buf,
                t,
                &mut v.rng_rel,
                &mut self.meas_buf,
            );
            for m in &self.meas_buf {
                // Only designed neighbours are tracked: the laws ignore everyone else (MODEL §7).
                // ID-less camera measurements go to the tracker's lost mode, which can only
                // attach them to a (designed) neighbour's lost track.
                if !m.is_identified() || self.spec.is_neighbour(i, m.target) {
                    v.inbox.push(*m);
                }
            }
        }
    }

    /// Advances one control period.
    pub fn step(&mut self) -> Result<(), SimError> {
        let t = self.t_s();
        if let Some(tp) = self.cfg.debug.panic_at_s {
            if t >= tp {
                panic!("debug.panic_at_s reached at t = {t:.3} s (test-only fault injection)");
            }
        }
        if let Some(tn) = self.cfg.debug.nan_at_s {
            if t >= tn {
                self.states[0].vel_w.x = f64::NAN;
            }
        }
        self.apply_timeline(t);
        let period = self.sensor.period_steps();
        if self.physics_step % period == 0 {
            self.capture(t);
        }
        self.steer(t);
        self.control(t);
        let zero = Vector3::zeros();
        for s in 0..self.substeps {
            let k = self.physics_step;
            let tk = k as f64 * self.dt_phys;
            if s > 0 && k % period == 0 {
                self.capture(tk);
            }
            for (i, st) in self.states.iter_mut().enumerate() {
                let v = &mut self.vehicles[i];
                let omega = if self.motors_off[i] {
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
                    if c && !self.in_contact[i] {
                        self.obstacle_contacts += 1;
                    }
                    self.in_contact[i] = c;
                }
            }
            self.physics_step += 1;
        }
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

    /// The steering layer (§5.2.2): the driver's command goes through the command link(s) to the
    /// UAVs. The external system sees only the true formation centre plus its measurement noise
    /// (and, for leader-follower, the leader's pose, as a teleoperator watching would).
    fn steer(&mut self, t: f64) {
        let dt = self.dt_ctrl;
        let n = self.vehicles.len();
        let h = self.spec.height_m;
        let st = &self.cfg.steering;
        let rel_t = self.steer_t0.map(|t0| t - t0);
        // The true formation centre: what the external system measures (plus its noise) and what
        // a teleoperator watching sees.
        let centre = self
            .states
            .iter()
            .fold(Vector3::zeros(), |a, s| a + s.pos_w)
            / n as f64;
        match st.mode {
            SteeringMode::VirtualStructure => {
                let fg = self.fgoto;
                let cmd = match (rel_t, st.driver) {
                    (Some(_), Driver::External) => {
                        let meas = noisy_centre(&st.external, &centre, &mut self.rng_ext);
                        self.external.as_mut().map(|e| e.step(t, Some(meas), dt))
                    }
                    (Some(tr), Driver::Teleop | Driver::RandomPoints) => {
                        self.teleop.as_ref().map(|tp| tp.vs_command(tr, h))
                    }
                    _ => None,
                }
                .unwrap_or(VsCommand {
                    u_vfx: fg[0],
                    u_vfy: fg[1],
                    u_zf: fg[2],
                    u_wfz: fg[3],
                });
                for i in 0..n {
                    self.links_vs[i].send(t, cmd, &mut self.rng_links[i]);
                    // A dead link holds the formation in place (the thesis's worst case, L10280).
                    self.vehicles[i].vs_cmd = self.links_vs[i]
                        .receive(t)
                        .unwrap_or(VsCommand::hold(fg[2]));
                }
            }
            SteeringMode::LeaderFollower => {
                let Some(tr) = rel_t else { return };
                let l = self.spec.leader;
                let cmd = match st.driver {
                    Driver::External => {
                        let s = &self.states[l];
                        let meas = noisy_centre(&st.external, &centre, &mut self.rng_ext);
                        self.external
                            .as_mut()
                            .map(|e| e.step_leader(t, s.pos_w, yaw(&s.q_wb), Some(meas), dt))
                    }
                    Driver::RandomPoints if self.points.is_some() => {
                        let s = &self.states[l];
                        let pt = self.points.as_mut().unwrap();
                        let (v, ev) = pt.command(t, s.pos_w.xy(), yaw(&s.q_wb));
                        if let Some(e) = ev {
                            self.events.push(SimEvent {
                                t_s: t,
                                uav: l,
                                what: match e {
                                    PointsEvent::Reached(k) => format!("point_reached {k}"),
                                    PointsEvent::Leaving(k) => format!("point_leaving {k}"),
                                },
                            });
                        }
                        Some((v, 0.0))
                    }
                    // The script is written in the formation frame ("away from the formation",
                    // L10506); the teleoperator, watching the formation and the leader, turns it
                    // into the leader's flying frame: v_l = R(ψ̂_f − ψ_l) v_F. (Reading it as the
                    // leader's own frame sent the leader *into* the formation: with aperture
                    // control the front UAV faces its neighbours, backwards.)
                    Driver::Teleop | Driver::RandomPoints => self.teleop.as_ref().map(|tp| {
                        let (v, w) = tp.command(tr);
                        let s = &self.states[l];
                        let psi_l = yaw(&s.q_wb);
                        let psi_f = watched_heading(
                            Some(centre.xy()),
                            s.pos_w.xy(),
                            self.spec.pos_f[l],
                            wrap_pi(psi_l - self.spec.yaw_f[l]),
                        );
                        let v_l = rot2(psi_f - psi_l, &v);
                        (Vector3::new(v_l.x, v_l.y, 0.0), w)
                    }),
                    Driver::Timeline => None,
                };
                if let Some(c) = cmd {
                    self.link_leader.send(t, c, &mut self.rng_links[l]);
                    let (v, w) = self
                        .link_leader
                        .receive(t)
                        .unwrap_or((Vector3::zeros(), 0.0));
                    self.vehicles[l].vgoto_l = v;
                    self.vehicles[l].vgoto_yaw_rate = w;
                }
            }
        }
    }

    /// The external system's estimate (centre, velocity, heading), when it runs.
    pub fn external_estimate(&self) -> Option<(Vector3<f64>, Vector3<f64>, f64)> {
        self.external.as_ref().map(|e| e.estimate())
    }

    /// The external system, when it runs.
    pub fn external(&self) -> Option<&ExternalSystem> {
        self.external.as_ref()
    }

    /// Steps 2–4 of the step order for every vehicle.
    fn control(&mut self, t: f64) {
        let dt = self.dt_ctrl;
        let mass = self.quad.mass_kg;
        let lf = self.cfg.steering.mode == SteeringMode::LeaderFollower;
        for i in 0..self.vehicles.len() {
            let st = self.states[i];
            let v = &mut self.vehicles[i];
            // Self sensors and KF (Eqs 4.2–4.3).
            let mut m = measure_self(
                &self.cfg.self_sensors,
                &st.pos_w,
                &st.vel_w,
                &st.q_wb,
                &st.omega_b,
                t,
                &mut v.rng_self,
            );
            // One IMU serves the auto-pilot's AHRS and the KF: both see the same attitude bias, so
            // the KF's disturbance estimate f absorbs the acceleration error it causes.
            m.phi += v.ahrs_bias[0];
            m.theta += v.ahrs_bias[1];
            let thrust_per_mass = if self.motors_off[i] {
                0.0
            } else {
                v.cmd.thrust_n / mass
            };
            v.self_est
                .predict(thrust_per_mass, m.phi, m.theta, m.yaw_rate, dt);
            v.self_est.update(&m);
            let own_ok = m.height_m.is_some() && m.vel_h_l.is_some();
            v.last_self = Some(m);
            // Neighbour tracker (Eqs 4.4–4.5): predict, then the measurements whose delay is over.
            v.tracker
                .predict(dt, &v.self_est.ego_accel_l(), m.yaw_rate, t);
            let delay = self.sensor.delay_s();
            let mut k = 0;
            while k < v.inbox.len() {
                if v.inbox[k].t_capture_s + delay <= t + 1e-9 {
                    let meas = v.inbox.remove(k);
                    let used = v.tracker.update(&meas, t);
                    // The delivery rate counts identified measurements, and ID-less ones only
                    // when the lost mode used them.
                    if used || meas.is_identified() {
                        v.delivered += 1;
                    }
                } else {
                    k += 1;
                }
            }
            v.has_operated |= v.fsm.mode() == FlightMode::Operating;
            // Safety trigger 1 (§6.1.1, L8140): a lost designed neighbour is dropped from the
            // laws (weights renormalise over the tracked ones) with a warning; a follower whose
            // leader — the leader itself, or with the hierarchy its upstream group L(k−1)
            // (MODEL §8) — is lost hovers in WAITING until an operate command.
            for (slot, &j) in self.spec.neighbours[i].iter().enumerate() {
                let tracked = v.tracker.is_tracked(j);
                if v.was_tracked[slot] && !tracked && v.fsm.mode() == FlightMode::Operating {
                    self.events.push(SimEvent {
                        t_s: t,
                        uav: i,
                        what: format!("neighbour_lost {j}"),
                    });
                }
                v.was_tracked[slot] = tracked;
            }
            if lf && !self.upstream[i].is_empty() {
                let tracked = self.upstream[i].iter().any(|&j| v.tracker.is_tracked(j));
                // A leader is *lost* only after it has been tracked: a camera still decoding a
                // neighbour's ID at `operate` is not a loss (it would send the UAV to WAITING
                // before the formation even starts).
                let was = v.upstream_seen;
                v.upstream_seen |= tracked;
                if was && !tracked && !v.leader_lost && v.fsm.mode() == FlightMode::Operating {
                    v.leader_lost = true;
                    v.fsm.command(FlightCommand::LeaderLost, t);
                    self.events.push(SimEvent {
                        t_s: t,
                        uav: i,
                        what: "leader_lost".into(),
                    });
                } else if tracked && v.leader_lost {
                    v.leader_lost = false;
                    v.fsm.command(FlightCommand::LeaderBack, t);
                    self.events.push(SimEvent {
                        t_s: t,
                        uav: i,
                        what: "leader_back".into(),
                    });
                }
            }
            let z = v.self_est.z();
            let vel_l = v.self_est.vel_l();
            let f_l = v.self_est.dist_l();
            let sp = v.fsm.tick(t, own_ok, z, dt);
            for tr in v.fsm.take_events() {
                self.events.push(SimEvent {
                    t_s: tr.t_s,
                    uav: i,
                    what: format!("mode {:?} -> {:?} ({:?})", tr.from, tr.to, tr.cause)
                        .to_lowercase(),
                });
            }
            self.motors_off[i] = matches!(sp, OuterSetpoint::MotorsOff);
            let ap = &self.cfg.autopilot;
            v.cmd = match sp {
                OuterSetpoint::MotorsOff => {
                    v.formation_cmd = FormationCommand::default();
                    AttitudeCommand {
                        thrust_n: 0.0,
                        phi_d: 0.0,
                        theta_d: 0.0,
                        yaw_rate_d: 0.0,
                    }
                }
                OuterSetpoint::Hold { z_d_m } => {
                    let a = hold_accel(ap, z_d_m, z, vel_l.z, &vel_l.xy());
                    v.formation_cmd = FormationCommand {
                        accel_l: a,
                        yaw_rate: 0.0,
                    };
                    accel_to_attitude(ap, &self.quad, &a, &f_l, 0.0)
                }
                OuterSetpoint::Descend { rate_mps } => {
                    let a = descend_accel(ap, rate_mps, vel_l.z, &vel_l.xy());
                    v.formation_cmd = FormationCommand {
                        accel_l: a,
                        yaw_rate: 0.0,
                    };
                    accel_to_attitude(ap, &self.quad, &a, &f_l, 0.0)
                }
                OuterSetpoint::Formation => {
                    v.nbr_buf.clear();
                    // Before the `formation` command the consensus terms are off: the UAV only
                    // tracks its own velocity and height commands.
                    let designed: &[usize] = if v.formation_on {
                        &self.spec.neighbours[i]
                    } else {
                        &[]
                    };
                    for &j in designed {
                        if let Some(tr) = v.tracker.get(j) {
                            v.nbr_buf.push(NeighbourEstimate {
                                id: j,
                                rel_pos_l: tr.rel_pos_l(),
                                rel_vel_l: tr.rel_vel_l(),
                                rel_yaw: tr.rel_yaw(),
                                weight: 0.0,
                            });
                        }
                    }
                    // L_ij = 1/N_i over the designed neighbours currently tracked (MODEL §7), or
                    // the hierarchical weights of §7.2.4 (MODEL §8).
                    if self.cfg.steering.hierarchy && lf {
                        apply_hierarchical_weights(&self.spec, &self.groups, i, &mut v.nbr_buf);
                    } else {
                        let w = 1.0 / v.nbr_buf.len().max(1) as f64;
                        for nb in &mut v.nbr_buf {
                            nb.weight = w;
                        }
                    }
                    let own = OwnEstimate { z_m: z, vel_l };
                    // The steering command: the leader's `vgoto` (leader-follower), or each UAV's
                    // own reading of the broadcast formation command (Eq 5.25, virtual structure).
                    let (v_d_l, z_d, yaw_ff) = if lf {
                        (v.vgoto_l, v.z_cmd_m, v.vgoto_yaw_rate)
                    } else {
                        let vs = interpret_full(
                            &self.spec,
                            i,
                            &v.nbr_buf,
                            &v.vs_cmd,
                            self.cfg.steering.centre_estimate,
                        );
                        v.vs_interp = vs;
                        // The k_v consensus of Eqs 4.9–4.10 drives relative velocities to zero,
                        // which damps every commanded rotation of the structure. Each UAV instead
                        // compares v_ij with the relative velocity of the commanded rigid motion,
                        // ω_f × x_ij (ω_f = u_wfz, broadcast; x_ij measured) [our choice, beyond
                        // the printed laws: without it the formation turns at a fraction of u_wfz].
                        let w = v.vs_cmd.u_wfz;
                        for nb in &mut v.nbr_buf {
                            let x = nb.rel_pos_l;
                            nb.rel_vel_l.x += w * x.y;
                            nb.rel_vel_l.y -= w * x.x;
                        }
                        (Vector3::new(vs.v_h_d_l.x, vs.v_h_d_l.y, 0.0), vs.z_d, 0.0)
                    };
                    let mut fc = if self.cfg.control.fov_constraints {
                        let (fc, term) = fov_law(
                            &self.gains,
                            &self.aperture,
                            &self.spec,
                            i,
                            &own,
                            &v.nbr_buf,
                            &v_d_l,
                            z_d,
                        );
                        v.aperture = term;
                        fc
                    } else {
                        baseline_law(&self.gains, &self.spec, i, &own, &v.nbr_buf, &v_d_l, z_d)
                    };
                    fc.yaw_rate = (fc.yaw_rate + yaw_ff)
                        .clamp(-self.gains.yaw_rate_max, self.gains.yaw_rate_max);
                    // Optional proximity-sensor avoidance (beyond the thesis, off by default;
                    // `control::avoidance`): part of the formation controller's output, so ψ_b
                    // rotates it too.
                    if self.cfg.control.avoidance.enabled {
                        let a = repulsion(
                            &self.cfg.control.avoidance,
                            &self.world,
                            &st.pos_w,
                            yaw(&st.q_wb),
                            self.cfg.course.body_radius_m,
                        );
                        fc.accel_l.x += a.x;
                        fc.accel_l.y += a.y;
                    }
                    // ψ_b (MODEL §1): the desired horizontal acceleration reaches the low-level
                    // controller rotated by the UAV's constant calibration bias.
                    let ah = rot2(v.psi_b, &Vector2::new(fc.accel_l.x, fc.accel_l.y));
                    fc.accel_l.x = ah.x;
                    fc.accel_l.y = ah.y;
                    v.formation_cmd = fc;
                    accel_to_attitude(ap, &self.quad, &fc.accel_l, &f_l, fc.yaw_rate)
                }
            };
        }
    }
}
