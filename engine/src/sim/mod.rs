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
use crate::config::{BiasMode, Command, ScenarioConfig, SensorKind, StartKind, SteeringMode};
use crate::control::formation::{
    FormationCommand, FormationGains, FormationSpec, NeighbourEstimate, OwnEstimate, baseline_law,
};
use crate::dynamics::{self, PropellerNoise, QuadState, QuadrotorParams};
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::math::{euler, rot2};
use crate::rng::{Purpose, stream, world_stream};
use crate::sensors::camera::CameraSystem;
use crate::sensors::ideal::IdealSensor;
use crate::sensors::self_sensors::measure_self;
use crate::sensors::{RelMeasurement, RelativeSensor};
use nalgebra::{Vector2, Vector3};
use rand::RngExt;
use vehicle::Vehicle;

/// The relative sensor of a run, selected by `sensor.kind` (closed set, STYLE.md).
#[derive(Clone, Debug)]
pub enum SensorSystem {
    /// Truth + Gaussian noise.
    Ideal(IdealSensor),
    /// Camera and LED markers (§5.1.1).
    Camera(Box<CameraSystem>),
}

/// Dispatch over the closed set of sensors (each new sensor adds one arm per method).
impl RelativeSensor for SensorSystem {
    fn detectable(&self, states: &[QuadState], i: usize, j: usize) -> bool {
        match self {
            SensorSystem::Ideal(s) => s.detectable(states, i, j),
            SensorSystem::Camera(s) => s.detectable(states, i, j),
        }
    }
    fn period_steps(&self) -> u64 {
        match self {
            SensorSystem::Ideal(s) => s.period_steps(),
            SensorSystem::Camera(s) => s.period_steps(),
        }
    }
    fn max_range_m(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.max_range_m(),
            SensorSystem::Camera(s) => s.max_range_m(),
        }
    }
    fn delay_s(&self) -> f64 {
        match self {
            SensorSystem::Ideal(s) => s.delay_s(),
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
    /// The configuration cannot be simulated.
    #[error("invalid scenario: {0}")]
    Config(String),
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
    meas_buf: Vec<RelMeasurement>,
    cand_buf: Vec<usize>,
    events: Vec<SimEvent>,
}

impl Simulation {
    /// Builds the run: places the UAVs on the ground (world stream), draws their ψ_b, and sets up
    /// every onboard stack. The config must have passed [`ScenarioConfig::validate`].
    pub fn new(cfg: &ScenarioConfig, seed: u64) -> Result<Self, SimError> {
        cfg.validate().map_err(|v| {
            SimError::Config(
                v.iter()
                    .map(|i| format!("{}: expected {}, found {}", i.key, i.expected, i.found))
                    .collect::<Vec<_>>()
                    .join("; "),
            )
        })?;
        let n = cfg.formation.n_uav;
        let spec = FormationSpec::from_config(&cfg.formation);
        let quad = cfg.vehicle.clone();
        let sensor = match cfg.sensor.kind {
            SensorKind::Ideal => SensorSystem::Ideal(IdealSensor::new(
                &cfg.sensor.ideal,
                cfg.sensor.max_range_m,
                cfg.sim.physics_hz,
            )),
            SensorKind::Camera => SensorSystem::Camera(Box::new(CameraSystem::new(
                &cfg.sensor.camera,
                cfg.sensor.max_range_m,
                cfg.vehicle.arm_m,
                n,
                cfg.sim.physics_hz,
            ))),
            k => {
                return Err(SimError::Config(format!(
                    "sensor.kind {k:?} is not available in this engine version"
                )));
            }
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
                    inbox: Vec::with_capacity(4 * n),
                    nbr_buf: Vec::with_capacity(n),
                    leader_lost: false,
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
        let mut timeline = cfg.timeline.clone();
        timeline.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
        Ok(Self {
            gains: FormationGains::from_config(&cfg.control),
            cfg: cfg.clone(),
            spec,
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
    /// The relative sensor (for diagnostics, e.g. the camera's last detections).
    pub fn sensor(&self) -> &SensorSystem {
        &self.sensor
    }
    /// The desired geometry and graph.
    pub fn spec(&self) -> &FormationSpec {
        &self.spec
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

    fn apply_timeline(&mut self, t: f64) {
        while self.next_event < self.timeline.len()
            && self.timeline[self.next_event].t_s <= t + 1e-9
        {
            let ev = self.timeline[self.next_event].clone();
            self.next_event += 1;
            let targets: Vec<usize> = match (ev.command, ev.uav) {
                (_, Some(u)) => vec![u],
                (Command::Vgoto, None) => vec![self.spec.leader],
                (_, None) => (0..self.vehicles.len()).collect(),
            };
            for u in targets {
                let v = &mut self.vehicles[u];
                match ev.command {
                    Command::Takeoff => {
                        v.fsm.command(FlightCommand::Takeoff, t);
                    }
                    Command::Operate => {
                        v.fsm.command(FlightCommand::Operate, t);
                    }
                    Command::Stop => {
                        v.fsm.command(FlightCommand::Stop, t);
                    }
                    Command::Land => {
                        v.fsm.command(FlightCommand::Land, t);
                    }
                    Command::Vgoto => {
                        v.vgoto_l = Vector3::from(ev.v_mps);
                        v.vgoto_yaw_rate = ev.yaw_rate_dps.to_radians();
                    }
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
                if self.spec.is_neighbour(i, m.target) {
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
                    let (phi, theta, _) = euler(&st.q_wb);
                    v.autopilot.inner_step(
                        &v.cmd,
                        phi + v.ahrs_bias[0],
                        theta + v.ahrs_bias[1],
                        &st.omega_b,
                    )
                };
                let f = v.prop_noise.factors(tk, &mut v.rng_thrust);
                dynamics::step(&self.quad, st, &omega, &f, &zero, self.dt_phys);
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

    /// Steps 2–4 of the step order for every vehicle.
    fn control(&mut self, t: f64) {
        let dt = self.dt_ctrl;
        let mass = self.quad.mass_kg;
        let lf = self.cfg.steering.mode == SteeringMode::LeaderFollower;
        let leader = self.spec.leader;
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
                    v.tracker.update(&meas, t);
                    v.delivered += 1;
                } else {
                    k += 1;
                }
            }
            // Safety trigger 1 (§6.1.1, L8140): a follower whose leader is a designed neighbour and is
            // no longer tracked hovers in WAITING until it is back.
            if lf && i != leader && self.spec.is_neighbour(i, leader) {
                let tracked = v.tracker.is_tracked(leader);
                if !tracked && !v.leader_lost && v.fsm.mode() == FlightMode::Operating {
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
                    for &j in &self.spec.neighbours[i] {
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
                    // L_ij = 1/N_i over the designed neighbours currently tracked (MODEL §7).
                    let w = 1.0 / v.nbr_buf.len().max(1) as f64;
                    for nb in &mut v.nbr_buf {
                        nb.weight = w;
                    }
                    let own = OwnEstimate { z_m: z, vel_l };
                    let mut fc = baseline_law(
                        &self.gains,
                        &self.spec,
                        i,
                        &own,
                        &v.nbr_buf,
                        &v.vgoto_l,
                        self.spec.height_m,
                    );
                    fc.yaw_rate = (fc.yaw_rate + v.vgoto_yaw_rate)
                        .clamp(-self.gains.yaw_rate_max, self.gains.yaw_rate_max);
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
