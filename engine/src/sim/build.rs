//! Construction of a run ([`Simulation::new`]): the relative sensor, the UAVs on the ground (world
//! stream), each onboard stack with its ψ_b and AHRS bias draws, the lost-leader upstream groups,
//! the aperture parameters, the steering layer and the timeline.
//!
//! The world stream's draws happen in a fixed order — the start offsets, then the random-points
//! script — so adding a consumer elsewhere never moves them.

use super::faults::FaultInjection;
use super::steering::Steering;
use super::timeline::Timeline;
use super::vehicle::Vehicle;
use super::{SensorSystem, SimError, Simulation};
use crate::autopilot::{AttitudeCommand, Autopilot, FlightStateMachine};
use crate::config::{BiasMode, ScenarioConfig};
use crate::control::aperture::{ApertureParams, ApertureTerm};
use crate::control::formation::StartKind;
use crate::control::formation::{FormationCommand, FormationGains, FormationSpec};
use crate::control::steering::SteeringMode;
use crate::control::steering::leader_follower::{hop_groups, upstream};
use crate::control::steering::virtual_structure::{VsCommand, VsInterpretation};
use crate::dynamics::{self, PropellerNoise, QuadState};
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::rng::{ChaCha8Rng, Purpose, stream, world_stream};
use crate::sensors::RelativeSensor;
use crate::sensors::camera::CameraSystem;
use crate::sensors::config::SensorKind;
use crate::sensors::ideal::IdealSensor;
use crate::sensors::ir::IrSensor;
use crate::spatial::SpatialGrid;
use crate::world::World;
use nalgebra::Vector3;
use rand::RngExt;

impl Simulation {
    /// Builds the run: places the UAVs on the ground (world stream), draws their ψ_b, and sets up
    /// every onboard stack. Fails with every issue [`ScenarioConfig::validate`] finds.
    pub fn new(cfg: &ScenarioConfig, seed: u64) -> Result<Self, SimError> {
        cfg.validate().map_err(SimError::Config)?;
        let n = cfg.formation.n_uav;
        let spec = FormationSpec::from_config(&cfg.formation);
        let quad = cfg.vehicle.clone();
        let sensor = relative_sensor(cfg, &spec, seed);
        let mut world = world_stream(seed);
        let states = start_states(cfg, &spec, &mut world);
        let substeps = (cfg.sim.physics_hz / cfg.sim.control_hz) as u64;
        let dt_phys = 1.0 / cfg.sim.physics_hz as f64;
        let vehicles = (0..n).map(|i| vehicle(cfg, &spec, i, seed)).collect();
        let groups = hop_groups(&spec, spec.leader);
        let upstream = lost_leader_upstream(cfg, &spec, &groups);
        let steering = Steering::new(&cfg.steering, &cfg.course, &spec, n, seed, &mut world);
        // Cells as wide as the widest pairwise range of a step: the sensor's candidate range
        // (for IR the interference range of the channel, which can exceed the sensing range;
        // the metrics' collision distance is far smaller).
        let cell_m = sensor
            .candidate_range_m()
            .max(cfg.sensor.max_range_m)
            .max(cfg.metrics.collision_distance_m);
        let mut grid = SpatialGrid::new(cell_m, n);
        grid.rebuild(states.iter().map(|s| &s.pos_w));
        Ok(Self {
            grid,
            gains: FormationGains::from_config(&cfg.control),
            aperture: aperture_params(cfg),
            cfg: cfg.clone(),
            step_consts: dynamics::StepConsts::new(&quad, dt_phys),
            quad,
            states,
            vehicles,
            sensor,
            physics_step: 0,
            substeps,
            dt_phys,
            dt_ctrl: dt_phys * substeps as f64,
            end_step: (cfg.sim.duration_s * cfg.sim.physics_hz as f64).round() as u64,
            timeline: Timeline::new(cfg.timeline.clone(), cfg.metrics.converged_hold_s),
            steering,
            world: World::for_course(&cfg.course, seed),
            groups,
            upstream,
            spec,
            in_contact: vec![false; n],
            obstacle_contacts: 0,
            crashed: vec![false; n],
            crashes: 0,
            onsets: Vec::with_capacity(4 * n),
            pair_cand: Vec::with_capacity(4 * n),
            pairs_touching: Vec::with_capacity(4 * n),
            pairs_now: Vec::with_capacity(4 * n),
            uav_contacts: 0,
            meas_buf: Vec::with_capacity(n),
            cand_buf: Vec::with_capacity(n),
            events: Vec::new(),
            faults: FaultInjection::arm(&cfg.debug),
        })
    }
}

/// Advice on a scenario that is valid but will not fly as its size suggests: the IR channel's
/// super-slots or beacon-code sets fewer than the markers one receiver hears at the desired shape
/// (the adaptive TDMA then leaves markers colliding or silent, MODEL §13 — the channel is the
/// physics of the design, so this is advice, not a refusal), and the virtual structure's printed
/// centre estimate (Eq 5.29) on a formation beyond the thesis's six, where it is a local
/// centroid. Each line names the keys to set. Computed once at load time from the desired shape.
pub fn advisories(cfg: &ScenarioConfig) -> Vec<String> {
    let spec = FormationSpec::from_config(&cfg.formation);
    let n = spec.pos_f.len();
    let mut out = Vec::new();
    if let SensorSystem::Ir(ir) = relative_sensor(cfg, &spec, 0) {
        let r2 = ir.interference_range_m().powi(2);
        // Markers one receiver hears (itself included), at the desired shape: O(N²) once here,
        // never in a step.
        let heard = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| (spec.pos_f[j] - spec.pos_f[i]).norm_squared() <= r2)
                    .count()
            })
            .max()
            .unwrap_or(0);
        let (slots, codes) = ir.channel_state();
        if heard as u32 > slots.n_values() {
            out.push(format!(
                "a receiver hears up to {heard} markers within the IR interference range ({:.1} m) at the \
                 desired shape, but the channel has {} super-slots (sensor.ir.channel.slots = {}): \
                 markers will collide or stay silent and the formation may break; for large formations \
                 set sensor.ir.channel.slots (up to 512: 64 super-slots, the report rate falls as \
                 1/slots)",
                ir.interference_range_m(),
                slots.n_values(),
                cfg.sensor.ir.channel.slots,
            ));
        }
        if heard as u32 > codes.n_values() {
            out.push(format!(
                "a receiver hears up to {heard} markers but the code book holds {} code sets \
                 (sensor.ir.ids.codes = {} at d_min {}): equal codes will be heard together; set \
                 sensor.ir.ids.codes (and sensor.ir.ids.d_min = 2 for more than 169)",
                codes.n_values(),
                cfg.sensor.ir.ids.codes,
                cfg.sensor.ir.ids.d_min,
            ));
        }
    }
    if n > 6
        && cfg.steering.mode == SteeringMode::VirtualStructure
        && cfg.steering.centre_estimate == crate::control::steering::CentreEstimate::Printed
    {
        out.push(format!(
            "{n} UAVs in a virtual structure with the printed centre estimate (Eq 5.29): on a \
             graph beyond the thesis's six it is a local centroid, so commanded rotations barely \
             turn the formation; set steering.centre_estimate = \"exact\" (docs/DEPARTURES.md)"
        ));
    }
    out
}

/// The relative sensor of `sensor.kind`, each seeing the course's obstacles.
fn relative_sensor(cfg: &ScenarioConfig, spec: &FormationSpec, seed: u64) -> SensorSystem {
    let n = cfg.formation.n_uav;
    match cfg.sensor.kind {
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
    }
}

/// The UAVs at rest on the ground at their formation positions, offset at random for `random`
/// starts.
fn start_states(
    cfg: &ScenarioConfig,
    spec: &FormationSpec,
    world: &mut ChaCha8Rng,
) -> Vec<QuadState> {
    let f = &cfg.formation;
    (0..f.n_uav)
        .map(|i| {
            let p = spec.pos_f[i];
            let (mut dx, mut dy, mut dpsi) = (0.0, 0.0, 0.0);
            // Draw the offsets even for `formation` starts so the world stream stays aligned.
            let u: [f64; 3] = std::array::from_fn(|_| world.random_range(-1.0..1.0));
            if f.start == StartKind::Random {
                dx = u[0] * f.start_spread_m;
                dy = u[1] * f.start_spread_m;
                dpsi = u[2] * f.start_yaw_spread_deg.to_radians();
            }
            QuadState::at_rest(Vector3::new(p.x + dx, p.y + dy, 0.0), spec.yaw_f[i] + dpsi)
        })
        .collect()
}

/// UAV `i`'s onboard stack before take-off, with its constant ψ_b (MODEL §1) and AHRS bias drawn
/// from its own streams.
fn vehicle(cfg: &ScenarioConfig, spec: &FormationSpec, i: usize, seed: u64) -> Vehicle {
    let nb = spec.neighbours[i].len();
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
        autopilot: Autopilot::new(&cfg.autopilot, &cfg.vehicle),
        fsm: FlightStateMachine::new(&cfg.autopilot),
        self_est: SelfStateEstimator::new(&cfg.estimation.self_state, 0.0),
        tracker: NeighbourTracker::for_ids(&cfg.estimation.tracker, &spec.neighbours[i]),
        last_self: None,
        cmd: AttitudeCommand {
            thrust_n: 0.0,
            phi_d: 0.0,
            theta_d: 0.0,
            yaw_rate_d: 0.0,
        },
        motors_off: true,
        formation_cmd: FormationCommand::default(),
        vgoto_l: Vector3::zeros(),
        vgoto_yaw_rate: 0.0,
        psi_b,
        ahrs_bias,
        // 150 ms of deliveries (three camera frames) of every designed neighbour (the only
        // ones `capture` delivers), plus the ID-less markers a camera may report (≤ MAX_SLOTS
        // per frame): sized by the neighbourhood, not by N.
        inbox: Vec::with_capacity(4 * (nb + 1) + 3 * crate::sensors::camera::extraction::MAX_SLOTS),
        nbr_buf: Vec::with_capacity(nb),
        leader_lost: false,
        upstream_seen: false,
        upstream_seen_mask: 0,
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
}

/// Per UAV: the designed neighbours whose loss sends it to the lost-leader hover.
///
/// MODEL §8: with or without the §7.2.4 hierarchy, a follower's "leader" for the lost-leader
/// trigger is its upstream group, its designed neighbours one hop nearer the leader (the leader
/// itself for its neighbours). Without this a UAV two hops away (UAV 4 of Fig 7.13a) could never
/// trigger. None under the virtual structure, which has no leader.
fn lost_leader_upstream(
    cfg: &ScenarioConfig,
    spec: &FormationSpec,
    groups: &[usize],
) -> Vec<Vec<usize>> {
    let lf = cfg.steering.mode == SteeringMode::LeaderFollower;
    (0..cfg.formation.n_uav)
        .map(|i| {
            if !lf || i == spec.leader {
                Vec::new()
            } else {
                upstream(spec, groups, i)
            }
        })
        .collect()
}

/// The aperture law's parameters (Eqs 5.20–5.21), with the relative sensor's horizontal FOV.
fn aperture_params(cfg: &ScenarioConfig) -> ApertureParams {
    let hfov_deg = match cfg.sensor.kind {
        SensorKind::Ideal => cfg.sensor.ideal.hfov_deg.unwrap_or(360.0),
        SensorKind::Camera => cfg.sensor.camera.resolved_hfov_deg(),
        SensorKind::Ir => 360.0,
    };
    ApertureParams {
        k_alpha: cfg.control.k_alpha,
        k_perp: cfg.control.k_perp,
        hfov_deg,
        sensor_dir_deg: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::Shape;
    use crate::control::steering::CentreEstimate;

    fn ir_vs(n: usize) -> ScenarioConfig {
        let mut c = ScenarioConfig::default();
        c.formation.n_uav = n;
        c.formation.shape = Shape::Hexagon;
        c.sensor.kind = SensorKind::Ir;
        c.steering.mode = SteeringMode::VirtualStructure;
        c
    }

    /// The thesis's sizes get no advice; a 50-UAV patch on the thesis's channel is told that its
    /// 7 super-slots and 8 code sets are fewer than the markers one receiver hears, and about the
    /// printed centre estimate; sized as the large-N runs size it, it is told nothing.
    #[test]
    fn advice_names_an_undersized_channel_and_the_local_centre_estimate() {
        assert!(
            advisories(&ir_vs(6)).is_empty(),
            "{:?}",
            advisories(&ir_vs(6))
        );
        let big = advisories(&ir_vs(50));
        assert_eq!(big.len(), 3, "{big:?}");
        assert!(big[0].contains("7 super-slots"), "{}", big[0]);
        assert!(big[1].contains("8 code sets"), "{}", big[1]);
        assert!(big[2].contains("steering.centre_estimate"), "{}", big[2]);
        let mut sized = ir_vs(50);
        sized.sensor.ir.channel.slots = 512;
        sized.sensor.ir.ids.d_min = 2;
        sized.sensor.ir.ids.codes = 256;
        sized.steering.centre_estimate = CentreEstimate::Exact;
        assert!(advisories(&sized).is_empty(), "{:?}", advisories(&sized));
    }
}
