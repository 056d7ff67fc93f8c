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
use crate::control::steering::leader_follower::{hop_groups, upstream};
use crate::control::steering::virtual_structure::{VsCommand, VsInterpretation};
use crate::control::steering::{CentreEstimate, SteeringMode};
use crate::dynamics::{self, PropellerNoise, QuadState};
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::rng::{ChaCha8Rng, Purpose, stream, world_stream};
use crate::sensors::RelativeSensor;
use crate::sensors::camera::CameraSystem;
use crate::sensors::config::SensorKind;
use crate::sensors::ideal::IdealSensor;
use crate::sensors::ir::IrSensor;
use crate::sensors::ir::geometry::IrGeometry;
use crate::spatial::SpatialGrid;
use crate::world::World;
use nalgebra::Vector3;
use rand::RngExt;

impl Simulation {
    /// Builds the run: places the UAVs on the ground (world stream), draws their ψ_b, and sets up
    /// every onboard stack. Fails with every issue [`ScenarioConfig::validate`] finds.
    pub fn new(cfg: &ScenarioConfig, seed: u64) -> Result<Self, SimError> {
        cfg.validate().map_err(SimError::Config)?;
        // A loaded scenario is resolved already (the loader resolves before the run id is
        // taken); one built in code may still say "auto".
        let resolved = resolve_auto(cfg);
        let cfg = &resolved;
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

/// The IR neighbourhood at the desired shape (O(N²) once at load, never in a step), `None`
/// without the IR sensor: the interference range R, the most markers one receiver hears (its
/// own included: the super-slots and code sets it takes to hear them all apart, so fewer means
/// collisions for certain — the notes, [`advisories`]), and the most markers within 2R of one
/// marker, itself included (every marker it could share a receiver with: that many super-slots
/// and code sets let every marker hold one no receiver hears twice, as a greedy colouring shows
/// — the sizing of `"auto"`, [`resolve_auto`]).
struct IrNeighbourhood {
    range_m: f64,
    heard: usize,
    conflicts: usize,
}

fn ir_neighbourhood(cfg: &ScenarioConfig, spec: &FormationSpec) -> Option<IrNeighbourhood> {
    let SensorSystem::Ir(ir) = relative_sensor(cfg, spec, 0) else {
        return None;
    };
    let range_m = ir.interference_range_m();
    let within = |r: f64| {
        let r2 = r * r;
        let n = spec.pos_f.len();
        (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&j| (spec.pos_f[j] - spec.pos_f[i]).norm_squared() <= r2)
                    .count()
            })
            .max()
            .unwrap_or(0)
    };
    Some(IrNeighbourhood {
        range_m,
        heard: within(range_m),
        conflicts: within(2.0 * range_m),
    })
}

/// The scenario with every `"auto"` key sized (docs/CONTRACT.md): run once at load, after
/// validation, so that the run, its `config_toml` and its `run_id` see numbers only.
///
/// - `sensor.ir.channel.slots = "auto"`: the thesis's 60 slots while their super-slots (7 for 4
///   beacons) outnumber the markers any one marker could share a receiver with (those within
///   twice the interference range at the desired shape, itself included); else 2 × beacons ×
///   that many, capped at the protocol's 64 super-slots (beyond, the markers' adaptive TDMA has
///   to find a sharing no receiver hears twice). Sizing to the markers one receiver hears is
///   not enough: measured on a 100-UAV patch (docs/CONTRACT.md), 37 super-slots left it broken
///   where 64 flew.
/// - `sensor.ir.ids.codes = "auto"` (the default): with an `"auto"` channel, the thesis's 32
///   codes while their colours (⌊32 / beacons⌋) cover that many markers, else one colour per
///   marker (at most 64), within the book at `d_min`; with a fixed channel the thesis's 32, so
///   that a channel set by hand keeps the thesis's book (and its note when undersized).
/// - `sensor.ir.ids.d_min = "auto"` (the default): 4 (ours, docs/DEPARTURES.md) when that book
///   holds the codes, else the largest distance that does.
/// - `steering.centre_estimate = "auto"`: `printed` (Eq 5.29) up to the thesis's six UAVs,
///   `exact` beyond.
///
/// Without the IR sensor the channel and the book resolve to the thesis's values; so does every
/// formation of the thesis's sizes, so its outputs are unchanged.
pub fn resolve_auto(cfg: &ScenarioConfig) -> ScenarioConfig {
    use crate::auto::OrAuto;
    use crate::sensors::ir::channel::THESIS_SLOTS;
    use crate::sensors::ir::config::IdConfig;
    use crate::sensors::ir::ids::{BOOK_CODES, CodeBook, DEFAULT_D_MIN};
    let mut out = cfg.clone();
    let ir = &cfg.sensor.ir;
    let wants = ir.channel.slots.is_auto() || ir.ids.codes.is_auto() || ir.ids.d_min.is_auto();
    let spec = FormationSpec::from_config(&cfg.formation);
    let n = spec.pos_f.len();
    if wants {
        let heard = ir_neighbourhood(cfg, &spec).map_or(0, |h| h.conflicts);
        let nb = IrGeometry::design(&ir.geometry, cfg.vehicle.arm_m, &ir.rss)
            .beacons
            .len()
            .max(1);
        let cap = crate::sensors::ir::mac::MAX_VALUES as usize;
        let auto_channel = ir.channel.slots.is_auto();
        let o = &mut out.sensor.ir;
        if auto_channel {
            let thesis = (THESIS_SLOTS as usize) / (2 * nb);
            let slots = if heard <= thesis {
                THESIS_SLOTS
            } else {
                (2 * nb * heard.min(cap)) as u32
            };
            o.channel.slots = OrAuto::Fixed(slots);
        }
        if ir.ids.codes.is_auto() {
            let thesis = BOOK_CODES / nb;
            let codes = if !auto_channel || heard <= thesis {
                // Within the book at a fixed distance (d_min 5 holds 18).
                match ir.ids.d_min {
                    OrAuto::Fixed(d) => BOOK_CODES
                        .min(CodeBook::book_of(d, 4096).seqs.len())
                        .max(nb),
                    OrAuto::Auto => BOOK_CODES,
                }
            } else {
                let want = nb * heard.min(cap);
                // Within the book at a fixed distance (its size is then what the note reports).
                match ir.ids.d_min {
                    OrAuto::Fixed(d) => want.min(CodeBook::book_of(d, 4096).seqs.len()).max(nb),
                    OrAuto::Auto => want,
                }
            };
            o.ids.codes = OrAuto::Fixed(codes);
        }
        if ir.ids.d_min.is_auto() {
            let codes = o.ids.codes_n();
            let at_default = CodeBook::book_of(DEFAULT_D_MIN, 4096).seqs.len() >= codes;
            o.ids.d_min = OrAuto::Fixed(if at_default {
                DEFAULT_D_MIN
            } else {
                IdConfig::d_min_for(codes)
            });
        }
    }
    if cfg.steering.centre_estimate == CentreEstimate::Auto {
        out.steering.centre_estimate = if n <= 6 {
            CentreEstimate::Printed
        } else {
            CentreEstimate::Exact
        };
    }
    out
}

/// Advice on a scenario that is valid but will not fly as its size suggests: the IR channel's
/// super-slots or beacon-code sets fewer than the markers one receiver hears at the desired shape
/// (the adaptive TDMA then leaves markers colliding or silent, MODEL §13 — the channel is the
/// physics of the design, so this is advice, not a refusal), and the virtual structure's printed
/// centre estimate (Eq 5.29) on a formation beyond the thesis's six, where it is a local
/// centroid. Each line names the keys to set. Computed once at load time from the desired shape,
/// on the scenario with its `"auto"` keys sized ([`resolve_auto`]).
pub fn advisories(cfg: &ScenarioConfig) -> Vec<String> {
    let cfg = &resolve_auto(cfg);
    let spec = FormationSpec::from_config(&cfg.formation);
    let n = spec.pos_f.len();
    let mut out = Vec::new();
    if let Some(IrNeighbourhood { range_m, heard, .. }) = ir_neighbourhood(cfg, &spec)
        && let SensorSystem::Ir(ir) = relative_sensor(cfg, &spec, 0)
    {
        let (slots, codes) = ir.channel_state();
        if heard as u32 > slots.n_values() {
            out.push(format!(
                "a receiver hears up to {heard} markers within the IR interference range ({range_m:.1} m) at the \
                 desired shape, but the channel has {} super-slots (sensor.ir.channel.slots = {}): \
                 markers will collide or stay silent and the formation may break; for large formations \
                 set sensor.ir.channel.slots = \"auto\" (sized for the formation, up to 64 \
                 super-slots) or a number up to 512 (the report rate falls as 1/slots)",
                slots.n_values(),
                cfg.sensor.ir.channel.slots,
            ));
        }
        if heard as u32 > codes.n_values() {
            out.push(format!(
                "a receiver hears up to {heard} markers but the code book holds {} code sets \
                 (sensor.ir.ids.codes = {} at d_min {}): equal codes will be heard together; set \
                 sensor.ir.channel.slots = \"auto\" (it sizes the book too) or \
                 sensor.ir.ids.codes (and sensor.ir.ids.d_min = 2 for more than 169)",
                codes.n_values(),
                cfg.sensor.ir.ids.codes,
                cfg.sensor.ir.ids.d_min,
            ));
        }
    }
    if n > 6
        && cfg.steering.mode == SteeringMode::VirtualStructure
        && cfg.steering.centre_estimate == CentreEstimate::Printed
    {
        out.push(format!(
            "{n} UAVs in a virtual structure with the printed centre estimate (Eq 5.29): on a \
             graph beyond the thesis's six it is a local centroid, so commanded rotations barely \
             turn the formation; set steering.centre_estimate = \"exact\" or \"auto\" \
             (docs/DEPARTURES.md)"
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
    use crate::auto::OrAuto;
    use crate::control::formation::Shape;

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
        sized.sensor.ir.channel.slots = OrAuto::Fixed(512);
        sized.sensor.ir.ids.d_min = OrAuto::Fixed(2);
        sized.sensor.ir.ids.codes = OrAuto::Fixed(256);
        sized.steering.centre_estimate = CentreEstimate::Exact;
        assert!(advisories(&sized).is_empty(), "{:?}", advisories(&sized));
        // An explicit channel too small keeps its note even with the book sized.
        let mut explicit = sized.clone();
        explicit.sensor.ir.channel.slots = OrAuto::Fixed(120);
        let e = advisories(&explicit);
        assert_eq!(e.len(), 1, "{e:?}");
        assert!(e[0].contains("15 super-slots"), "{}", e[0]);
    }

    /// `"auto"` is the thesis's channel, book and centre estimate at the thesis's sizes (so their
    /// outputs stay bit-identical), and beyond them the sizes the notes ask for: one word sizes
    /// a 100-UAV patch so that no note is left.
    #[test]
    fn auto_is_the_thesis_channel_at_its_sizes_and_sized_for_large_formations() {
        for n in [2, 4, 6] {
            let mut c = ir_vs(n);
            c.sensor.ir.channel.slots = OrAuto::Auto;
            c.steering.centre_estimate = CentreEstimate::Auto;
            let r = resolve_auto(&c);
            assert_eq!(r.sensor.ir.channel.slots, OrAuto::Fixed(60), "N = {n}");
            assert_eq!(r.sensor.ir.ids.codes, OrAuto::Fixed(32), "N = {n}");
            assert_eq!(r.sensor.ir.ids.d_min, OrAuto::Fixed(4), "N = {n}");
            assert_eq!(r.steering.centre_estimate, CentreEstimate::Printed);
            // The defaults (a fixed channel, an "auto" book) resolve to the thesis's too.
            let d = resolve_auto(&ir_vs(n)).sensor.ir;
            assert_eq!(
                (d.channel.slots, d.ids.codes, d.ids.d_min),
                (OrAuto::Fixed(60), OrAuto::Fixed(32), OrAuto::Fixed(4))
            );
        }
        let mut c = ir_vs(100);
        c.formation.graph = crate::control::formation::GraphKind::Nearest;
        assert_eq!(advisories(&c).len(), 3, "{:?}", advisories(&c));
        c.sensor.ir.channel.slots = OrAuto::Auto;
        c.steering.centre_estimate = CentreEstimate::Auto;
        assert!(advisories(&c).is_empty(), "{:?}", advisories(&c));
        let r = resolve_auto(&c);
        let spec = FormationSpec::from_config(&r.formation);
        let h = ir_neighbourhood(&r, &spec).unwrap();
        assert!(
            h.heard > 7 && h.conflicts > 64,
            "{} {}",
            h.heard,
            h.conflicts
        );
        // The protocol's most: 64 super-slots of 4 beacons × 2 slots, 64 colours of 4 codes,
        // which the book holds at d_min 2 (169 at 3–4) — the channel the scalability study sized
        // by hand.
        assert_eq!(r.sensor.ir.channel.slots, OrAuto::Fixed(512));
        assert_eq!(r.sensor.ir.ids.codes, OrAuto::Fixed(256));
        assert_eq!(r.sensor.ir.ids.d_min, OrAuto::Fixed(2));
        assert_eq!(r.steering.centre_estimate, CentreEstimate::Exact);
        // A 25-UAV patch: every marker within twice the interference range of every other, one
        // super-slot and one colour each, and the book at d_min 4 holds 100 codes.
        let mut m = c.clone();
        m.formation.n_uav = 25;
        let r25 = resolve_auto(&m);
        let h25 = ir_neighbourhood(&r25, &FormationSpec::from_config(&r25.formation)).unwrap();
        assert_eq!(h25.conflicts, 25);
        assert_eq!(r25.sensor.ir.channel.slots, OrAuto::Fixed(200));
        assert_eq!(r25.sensor.ir.ids.codes, OrAuto::Fixed(100));
        assert_eq!(r25.sensor.ir.ids.d_min, OrAuto::Fixed(4));
        assert!(advisories(&m).is_empty(), "{:?}", advisories(&m));
        assert_eq!(r.validate(), Ok(()));
        // Resolving twice changes nothing; a sensor other than IR keeps the thesis's channel.
        assert_eq!(resolve_auto(&r), r);
        c.sensor.kind = SensorKind::Ideal;
        let i = resolve_auto(&c);
        assert_eq!(i.sensor.ir.channel.slots, OrAuto::Fixed(60));
        assert_eq!(i.sensor.ir.ids.codes, OrAuto::Fixed(32));
    }
}
