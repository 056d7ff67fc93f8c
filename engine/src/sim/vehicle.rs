//! One UAV's onboard stack (Fig 4.2 / 6.1) and its per-control-period pipeline,
//! `Vehicle::onboard_step`: self-state KF → neighbour tracker → safety triggers (§6.1.1) →
//! state machine → formation controller (Eqs 4.9–4.13 or the aperture law, Eq 5.20) → ψ_b →
//! Eq 4.1's attitude set-point for the auto-pilot.
//!
//! Everything here sees only measurements and estimates: the self-sensor sample and proximity
//! reading of `OnboardInput`, the relative measurements in [`Vehicle::inbox`], and the shared
//! designed formation and parameters of `OnboardCtx`, which holds no true state. The true state
//! lives in [`super::Simulation`] and is touched only by the physics, the sensors' measurement
//! process (`super::sensing`) and the metrics.

use super::SimEvent;
use crate::autopilot::{
    AttitudeCommand, Autopilot, AutopilotConfig, FlightCommand, FlightMode, FlightStateMachine,
    OuterSetpoint, accel_to_attitude, descend_accel, hold_accel,
};
use crate::control::aperture::{ApertureParams, ApertureTerm, fov_law};
use crate::control::formation::{
    FormationCommand, FormationGains, FormationSpec, NeighbourEstimate, OwnEstimate, OwnReference,
    baseline_law,
};
use crate::control::steering::CentreEstimate;
use crate::control::steering::leader_follower::apply_hierarchical_weights;
use crate::control::steering::virtual_structure::{VsCommand, VsInterpretation, interpret_full};
use crate::dynamics::{PropellerNoise, QuadrotorConfig};
use crate::estimation::neighbour_tracker::NeighbourTracker;
use crate::estimation::self_state::SelfStateEstimator;
use crate::math::rot2;
use crate::rng::ChaCha8Rng;
use crate::sensors::RelMeasurement;
use crate::sensors::self_sensors::SelfMeasurement;
use nalgebra::{Vector2, Vector3};

/// The onboard state of one UAV.
#[derive(Clone, Debug)]
pub struct Vehicle {
    /// Index / ID.
    pub id: usize,
    /// Inner loop: attitude control + mixer.
    pub autopilot: Autopilot,
    /// DOWN/HOME/WAITING/OPERATING state machine (§6.1.1).
    pub fsm: FlightStateMachine,
    /// Self-state KF (Eqs 4.2–4.3).
    pub self_est: SelfStateEstimator,
    /// Neighbour tracker (Eqs 4.4–4.6).
    pub tracker: NeighbourTracker,
    /// The last self measurement (its φ, θ feed the KF input and the tracker).
    pub last_self: Option<SelfMeasurement>,
    /// Attitude/thrust set-point held between control steps.
    pub cmd: AttitudeCommand,
    /// The state machine's set-point is MOTORS OFF: no rotor speed, no thrust in the KF's input.
    pub motors_off: bool,
    /// Last formation-layer output (for the `series` table).
    pub formation_cmd: FormationCommand,
    /// `vgoto` velocity in the flying frame [m/s].
    pub vgoto_l: Vector3<f64>,
    /// `vgoto` yaw rate [rad/s].
    pub vgoto_yaw_rate: f64,
    /// ψ_b: rotation applied to the desired horizontal acceleration (MODEL §1) \[rad\].
    pub psi_b: f64,
    /// AHRS attitude bias (φ, θ) of the commercial auto-pilot \[rad\], constant per flight.
    pub ahrs_bias: [f64; 2],
    /// Relative measurements waiting out the sensor delay (FIFO by capture time).
    pub inbox: Vec<RelMeasurement>,
    /// Scratch buffer for the controller's neighbour list (reused: no allocation per step).
    pub nbr_buf: Vec<NeighbourEstimate>,
    /// The formation algorithms run (`formation` command); otherwise OPERATING only tracks the
    /// own velocity and height commands (Eqs 4.12–4.13 without consensus terms).
    pub formation_on: bool,
    /// Per designed neighbour (in `spec.neighbours[i]` order): tracked at the last step.
    pub was_tracked: Vec<bool>,
    /// The formation command as received over the link (virtual structure).
    pub vs_cmd: VsCommand,
    /// The last local interpretation of `vs_cmd` (Eq 5.25; for the series table).
    pub vs_interp: VsInterpretation,
    /// The last aperture-term diagnostics (Eq 5.21; for the series table).
    pub aperture: ApertureTerm,
    /// Has been OPERATING at least once.
    pub has_operated: bool,
    /// Height set-point z_d \[m\] (formation height, or a `vgoto` height).
    pub z_cmd_m: f64,
    /// Whether the lost-leader trigger currently holds this UAV in WAITING.
    pub leader_lost: bool,
    /// Whether some UAV of its upstream group has been tracked (the trigger fires on a loss).
    pub upstream_seen: bool,
    /// Under `lost_leader_trigger = "any"`: per upstream neighbour (bit k for `upstream[k]`, the
    /// first 64), whether it has been tracked once — only a leader once seen can be lost.
    pub upstream_seen_mask: u64,
    /// Relative measurements delivered to the tracker (for `rate_hz`).
    pub delivered: u64,
    /// Held thrust noise of the four propellers.
    pub prop_noise: PropellerNoise,
    /// Thrust-noise stream.
    pub rng_thrust: ChaCha8Rng,
    /// Self-sensor stream.
    pub rng_self: ChaCha8Rng,
    /// Relative-sensor stream.
    pub rng_rel: ChaCha8Rng,
}

/// What UAV `i`'s own sensors delivered for this control period, measured from its true state by
/// the sensors' measurement process (`super::sensing`). Relative measurements arrive separately,
/// through [`Vehicle::inbox`].
#[derive(Clone, Copy, Debug)]
pub(super) struct OnboardInput {
    /// The self-sensor sample (Eq 4.3, and the IMU/gyro of Eq 4.2 with the AHRS bias).
    pub(super) self_meas: SelfMeasurement,
    /// The proximity sensors' repulsion in the flying frame (`control::avoidance`), when
    /// avoidance is enabled.
    pub(super) avoidance_l: Option<Vector2<f64>>,
}

/// What every UAV's pipeline shares in one control period: the time, the designed formation and
/// the controllers' parameters. No true state and no world: a controller sees only its own
/// estimates and its relative sensors.
#[derive(Clone, Copy, Debug)]
pub(super) struct OnboardCtx<'a> {
    /// Time at the start of the period [s].
    pub(super) t: f64,
    /// Control period [s].
    pub(super) dt: f64,
    /// The desired geometry and graph.
    pub(super) spec: &'a FormationSpec,
    /// Formation-law gains (Eqs 4.9–4.13).
    pub(super) gains: &'a FormationGains,
    /// Aperture-law parameters (Eqs 5.20–5.21).
    pub(super) aperture: &'a ApertureParams,
    /// `control.fov_constraints`: the aperture law instead of the baseline law.
    pub(super) fov_constraints: bool,
    /// The vehicle model Eq 4.1 inverts (and the KF's thrust input uses).
    pub(super) quad: &'a QuadrotorConfig,
    /// The commercial auto-pilot's outer-loop parameters.
    pub(super) autopilot: &'a AutopilotConfig,
    /// The relative sensor's delivery delay [s].
    pub(super) sensor_delay_s: f64,
    /// `steering.mode = leader_follower` (otherwise the virtual structure).
    pub(super) leader_follower: bool,
    /// `steering.hierarchy`: §7.2.4's hierarchical weights (leader-follower).
    pub(super) hierarchy: bool,
    /// How a UAV reads the broadcast command's centre (virtual structure, Eq 5.29).
    pub(super) centre_estimate: CentreEstimate,
    /// `steering.rotation_compensation`: the ω_f × x_ij term of the consensus (virtual
    /// structure, beyond the printed laws).
    pub(super) rotation_compensation: bool,
    /// `steering.normalise_axis`: Eq 5.28's axis estimate normalised (virtual structure,
    /// beyond the printed law).
    pub(super) normalise_axis: bool,
    /// Hop groups from the leader (MODEL §8).
    pub(super) groups: &'a [usize],
    /// Per UAV: the designed neighbours whose loss triggers the lost-leader hover.
    pub(super) upstream: &'a [Vec<usize>],
    /// `steering.lost_leader_trigger = "any"`: one lost leader triggers the hover (§6.1.1).
    pub(super) lost_leader_any: bool,
}

impl Vehicle {
    /// Steps 3–4 of the step order for this UAV: estimators, safety triggers, state machine and
    /// controllers; returns the attitude/thrust set-point the auto-pilot holds over the period.
    /// Mode changes and safety triggers are logged to `events`.
    pub(super) fn onboard_step(
        &mut self,
        input: &OnboardInput,
        ctx: &OnboardCtx,
        events: &mut Vec<SimEvent>,
    ) -> AttitudeCommand {
        let m = input.self_meas;
        self.estimate(&m, ctx);
        self.has_operated |= self.fsm.mode() == FlightMode::Operating;
        self.neighbour_loss_trigger(ctx, events);
        if ctx.leader_follower && !ctx.upstream[self.id].is_empty() {
            self.leader_loss_trigger(ctx, events);
        }
        let own_ok = m.height_m.is_some() && m.vel_h_l.is_some();
        let sp = self.fsm.tick(ctx.t, own_ok, self.self_est.z(), ctx.dt);
        self.log_mode_changes(events);
        self.motors_off = matches!(sp, OuterSetpoint::MotorsOff);
        self.outer_loop(sp, input, ctx)
    }

    /// The self-state KF (Eqs 4.2–4.3) and the neighbour tracker (Eqs 4.4–4.5): predict, then
    /// the measurements whose delay is over.
    fn estimate(&mut self, m: &SelfMeasurement, ctx: &OnboardCtx) {
        let thrust_per_mass = if self.motors_off {
            0.0
        } else {
            self.cmd.thrust_n / ctx.quad.mass_kg
        };
        self.self_est
            .predict(thrust_per_mass, m.phi, m.theta, m.yaw_rate, ctx.dt);
        self.self_est.update(m);
        self.last_self = Some(*m);
        self.tracker
            .predict(ctx.dt, &self.self_est.ego_accel_l(), m.yaw_rate, ctx.t);
        self.deliver_due(ctx.sensor_delay_s, ctx.t);
    }

    /// Hands the tracker the relative measurements captured at least `delay_s` before `t`.
    fn deliver_due(&mut self, delay_s: f64, t: f64) {
        let mut k = 0;
        while k < self.inbox.len() {
            if self.inbox[k].t_capture_s + delay_s <= t + 1e-9 {
                let meas = self.inbox.remove(k);
                let used = self.tracker.update(&meas, t);
                // The delivery rate counts identified measurements, and ID-less ones only
                // when the lost mode used them.
                if used || meas.is_identified() {
                    self.delivered += 1;
                }
            } else {
                k += 1;
            }
        }
    }

    /// Safety trigger 1 (§6.1.1, L8140), first half: a lost designed neighbour is dropped from
    /// the laws (weights renormalise over the tracked ones) with a warning.
    fn neighbour_loss_trigger(&mut self, ctx: &OnboardCtx, events: &mut Vec<SimEvent>) {
        for (slot, &j) in ctx.spec.neighbours[self.id].iter().enumerate() {
            let tracked = self.tracker.is_tracked(j);
            if self.was_tracked[slot] && !tracked && self.fsm.mode() == FlightMode::Operating {
                events.push(SimEvent {
                    t_s: ctx.t,
                    uav: self.id,
                    what: format!("neighbour_lost {j}"),
                });
            }
            self.was_tracked[slot] = tracked;
        }
    }

    /// Safety trigger 1, second half: a follower whose leader — the leader itself, or with the
    /// hierarchy its upstream group L(k−1) (MODEL §8) — is lost hovers in WAITING until it is
    /// tracked again.
    fn leader_loss_trigger(&mut self, ctx: &OnboardCtx, events: &mut Vec<SimEvent>) {
        let (t, i) = (ctx.t, self.id);
        let (tracked, was) = if ctx.lost_leader_any {
            // §6.1.1 as printed (L8150–8154): the follower is fine only while every leader it
            // has once tracked is tracked; one lost leader triggers the hover.
            let mut lost_one = false;
            let was = self.upstream_seen_mask != 0;
            for (k, &j) in ctx.upstream[i].iter().enumerate().take(64) {
                let bit = 1u64 << k;
                if self.tracker.is_tracked(j) {
                    self.upstream_seen_mask |= bit;
                } else if self.upstream_seen_mask & bit != 0 {
                    lost_one = true;
                }
            }
            (self.upstream_seen_mask != 0 && !lost_one, was)
        } else {
            // Ours: the follower holds on while any one of its leaders is tracked.
            let tracked = ctx.upstream[i].iter().any(|&j| self.tracker.is_tracked(j));
            // A leader is *lost* only after it has been tracked: a camera still decoding a
            // neighbour's ID at `operate` is not a loss (it would send the UAV to WAITING
            // before the formation even starts).
            let was = self.upstream_seen;
            self.upstream_seen |= tracked;
            (tracked, was)
        };
        if was && !tracked && !self.leader_lost && self.fsm.mode() == FlightMode::Operating {
            self.leader_lost = true;
            self.fsm.command(FlightCommand::LeaderLost, t);
            events.push(SimEvent {
                t_s: t,
                uav: i,
                what: "leader_lost".into(),
            });
        } else if tracked && self.leader_lost {
            self.leader_lost = false;
            self.fsm.command(FlightCommand::LeaderBack, t);
            events.push(SimEvent {
                t_s: t,
                uav: i,
                what: "leader_back".into(),
            });
        }
    }

    /// Logs the state machine's transitions of this tick.
    fn log_mode_changes(&mut self, events: &mut Vec<SimEvent>) {
        for tr in self.fsm.take_events() {
            events.push(SimEvent {
                t_s: tr.t_s,
                uav: self.id,
                what: format!("mode {:?} -> {:?} ({:?})", tr.from, tr.to, tr.cause).to_lowercase(),
            });
        }
    }

    /// The state machine's set-point as an attitude command: motors off, the auto-pilot's own
    /// height hold or descent, or the formation controller.
    fn outer_loop(
        &mut self,
        sp: OuterSetpoint,
        input: &OnboardInput,
        ctx: &OnboardCtx,
    ) -> AttitudeCommand {
        let z = self.self_est.z();
        let vel_l = self.self_est.vel_l();
        let f_l = self.self_est.dist_l();
        let ap = ctx.autopilot;
        match sp {
            OuterSetpoint::MotorsOff => {
                self.formation_cmd = FormationCommand::default();
                AttitudeCommand {
                    thrust_n: 0.0,
                    phi_d: 0.0,
                    theta_d: 0.0,
                    yaw_rate_d: 0.0,
                }
            }
            OuterSetpoint::Hold { z_d_m } => {
                let a = hold_accel(ap, z_d_m, z, vel_l.z, &vel_l.xy());
                self.formation_cmd = FormationCommand {
                    accel_l: a,
                    yaw_rate: 0.0,
                };
                accel_to_attitude(ap, ctx.quad, &a, &f_l, 0.0)
            }
            OuterSetpoint::Descend { rate_mps } => {
                let a = descend_accel(ap, rate_mps, vel_l.z, &vel_l.xy());
                self.formation_cmd = FormationCommand {
                    accel_l: a,
                    yaw_rate: 0.0,
                };
                accel_to_attitude(ap, ctx.quad, &a, &f_l, 0.0)
            }
            OuterSetpoint::Formation => {
                let own = OwnEstimate { z_m: z, vel_l };
                let fc = self.formation_controller(input, ctx, &own);
                self.formation_cmd = fc;
                accel_to_attitude(ap, ctx.quad, &fc.accel_l, &f_l, fc.yaw_rate)
            }
        }
    }

    /// The formation controller in OPERATING: neighbour estimates and their weights, the
    /// steering reference, the formation law, then avoidance and ψ_b.
    fn formation_controller(
        &mut self,
        input: &OnboardInput,
        ctx: &OnboardCtx,
        own: &OwnEstimate,
    ) -> FormationCommand {
        self.collect_neighbours(ctx);
        self.weigh_neighbours(ctx);
        let (reference, yaw_ff) = self.steering_reference(ctx);
        let g = ctx.gains;
        let mut fc = if ctx.fov_constraints {
            let (fc, term) = fov_law(
                g,
                ctx.aperture,
                ctx.spec,
                self.id,
                own,
                &self.nbr_buf,
                &reference,
            );
            self.aperture = term;
            fc
        } else {
            baseline_law(g, ctx.spec, self.id, own, &self.nbr_buf, &reference)
        };
        fc.yaw_rate = (fc.yaw_rate + yaw_ff).clamp(-g.yaw_rate_max, g.yaw_rate_max);
        // Optional proximity-sensor avoidance (beyond the thesis, off by default;
        // `control::avoidance`): part of the formation controller's output, so ψ_b rotates it too.
        if let Some(a) = input.avoidance_l {
            fc.accel_l.x += a.x;
            fc.accel_l.y += a.y;
        }
        // ψ_b (MODEL §1): the desired horizontal acceleration reaches the low-level controller
        // rotated by the UAV's constant calibration bias.
        let ah = rot2(self.psi_b, &Vector2::new(fc.accel_l.x, fc.accel_l.y));
        fc.accel_l.x = ah.x;
        fc.accel_l.y = ah.y;
        fc
    }

    /// The tracked designed neighbours' estimates into `nbr_buf`. Before the `formation` command
    /// the consensus terms are off: the UAV only tracks its own velocity and height commands.
    fn collect_neighbours(&mut self, ctx: &OnboardCtx) {
        self.nbr_buf.clear();
        let designed: &[usize] = if self.formation_on {
            &ctx.spec.neighbours[self.id]
        } else {
            &[]
        };
        for &j in designed {
            if let Some(tr) = self.tracker.get(j) {
                self.nbr_buf.push(NeighbourEstimate {
                    id: j,
                    rel_pos_l: tr.rel_pos_l(),
                    rel_vel_l: tr.rel_vel_l(),
                    rel_yaw: tr.rel_yaw(),
                    weight: 0.0,
                });
            }
        }
    }

    /// L_ij = 1/N_i over the designed neighbours currently tracked (MODEL §7), or the
    /// hierarchical weights of §7.2.4 (MODEL §8).
    fn weigh_neighbours(&mut self, ctx: &OnboardCtx) {
        if ctx.hierarchy && ctx.leader_follower {
            apply_hierarchical_weights(ctx.spec, ctx.groups, self.id, &mut self.nbr_buf);
        } else {
            let w = 1.0 / self.nbr_buf.len().max(1) as f64;
            for nb in &mut self.nbr_buf {
                nb.weight = w;
            }
        }
    }

    /// The steering command as (the reference of Eqs 4.12–4.13, yaw-rate feed-forward): the
    /// `vgoto` of the leader (leader-follower), or this UAV's own reading of the broadcast
    /// formation command (Eq 5.25, virtual structure).
    fn steering_reference(&mut self, ctx: &OnboardCtx) -> (OwnReference, f64) {
        if ctx.leader_follower {
            let reference = OwnReference {
                z_m: self.z_cmd_m,
                vel_l: self.vgoto_l,
            };
            return (reference, self.vgoto_yaw_rate);
        }
        let vs = interpret_full(
            ctx.spec,
            self.id,
            &self.nbr_buf,
            &self.vs_cmd,
            ctx.centre_estimate,
            ctx.normalise_axis,
        );
        self.vs_interp = vs;
        if ctx.rotation_compensation {
            self.add_commanded_rotation();
        }
        let reference = OwnReference {
            z_m: vs.z_d,
            vel_l: Vector3::new(vs.v_h_d_l.x, vs.v_h_d_l.y, 0.0),
        };
        (reference, 0.0)
    }

    /// The k_v consensus of Eqs 4.9–4.10 drives relative velocities to zero, which damps every
    /// commanded rotation of the structure. Each UAV instead compares v_ij with the relative
    /// velocity of the commanded rigid motion, ω_f × x_ij (ω_f = u_wfz, broadcast; x_ij
    /// measured) [our choice, beyond the printed laws: without it the formation turns at a
    /// fraction of u_wfz]. Switched by `steering.rotation_compensation`.
    fn add_commanded_rotation(&mut self) {
        let w = self.vs_cmd.u_wfz;
        for nb in &mut self.nbr_buf {
            let x = nb.rel_pos_l;
            nb.rel_vel_l.x += w * x.y;
            nb.rel_vel_l.y -= w * x.x;
        }
    }
}
