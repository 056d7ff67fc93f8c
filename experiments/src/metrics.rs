//! Formation metrics from ground truth (MODEL §9, thesis §7.2.4, L10459): M1, break / recover / M2,
//! collisions. The controllers never see any of this; it reads the simulation's true states and
//! the sensor's geometric detectability only.
//!
//! - **M1** (instantaneous) = max over designed edges (L_ij ≠ 0) of |e_ij − e_ij,d|, e the true
//!   horizontal range. Reported as the run maximum, the time mean, the time std (so runs can be
//!   pooled as Fig 7.20's mean ± std), and the mean over the last 2 s.
//! - **Break**: a designed (directed) sensing edge i→j undetectable in truth for longer than
//!   T_rec, or a UAV with no detectable designed neighbour for longer than T_rec. Applying T_rec to
//!   the second condition too \[chosen\] keeps a one-sample occlusion from counting as a break; it
//!   then differs from the first only in what it reports.
//! - **Recovered**: after a break, every designed edge detectable again, continuously, for at
//!   least T_rec before the end. **m2_fail** = broke ∧ ¬recovered.
//! - **The thesis's break** (`metrics.break_rule = "law"`, L10467–10469, L10527–10529): a UAV
//!   without, for longer than T_rec, the detectable neighbours its law needs (LF follower: its
//!   leader(s), as its lost-leader trigger counts them; VS: any one designed neighbour); recovered
//!   when every UAV has them again for T_rec before the end. Both rules are measured in every run
//!   (`m2_fail_edge`, `m2_fail_law`); `break_rule` picks the one behind `broke` / `m2_fail`.
//! - **A crash** (`course.contact = "crash"`) breaks the formation under both rules at once, for
//!   good: the formation has lost a member.
//! - **Thesis-window M1** (`m1_steer_*`): from the first scripted manoeuvre (`steer`; "multiple
//!   translation and rotation maneuvers", L10384) on, only while the formation is intact (the
//!   chosen break rule's condition not holding, no crash): no take-off, no broken-formation
//!   distances.
//! - **Segments**: located by the course teleoperator's monotonic progress along the centreline
//!   (the path point at the largest arc length reached), else by the true centre; each segment's
//!   intact-only M1 and the breaks that began in it.
//! - **Collisions**: onsets of two UAV centres closer than `collision_distance_m` (3-D), or with
//!   `course.uav_contact = "solid"` the simulation's onsets of body contact; plus obstacle
//!   contacts. Each contact onset's impact speed goes to `contact_speeds_mps`.
//! - **Follow** (an addition beyond the thesis, since M1 alone rewards a formation that does not
//!   move): per OPERATING sample, the achieved horizontal speed of the true centroid and turn rate
//!   of the best-fit (2-D Kabsch) rotation of the true positions about it, both from consecutive
//!   samples, against what the steering layer commanded ([`Simulation::formation_command`]).

use engine::sim::Simulation;
use std::collections::VecDeque;

/// Window of `m1_final_m` \[s\] (CONTRACT.md: the last 2 s of the run).
pub const FINAL_WINDOW_S: f64 = 2.0;

/// Accumulates the metrics of one run, sampled once per control period.
#[derive(Clone, Debug)]
pub struct MetricsAccumulator {
    t_rec_s: f64,
    collision_d2: f64,
    settle_s: f64,
    /// Designed edges (i < j) with their desired range.
    edges: Vec<(usize, usize, f64)>,
    /// Directed designed edges and the time each became undetectable (None = detectable).
    directed: Vec<(usize, usize, Option<f64>)>,
    /// Per UAV: since when it has had no detectable designed neighbour.
    isolated_since: Vec<Option<f64>>,
    /// When the whole designed graph last became detectable (None = not whole now).
    whole_since: Option<f64>,
    start_t: Option<f64>,
    n_samples: u64,
    sum: f64,
    sumsq: f64,
    max: f64,
    last: VecDeque<(f64, f64)>,
    last_m1: f64,
    broke_at: Option<f64>,
    /// UAV pairs (i < j) in contact at the last sample, sorted: sparse, as few pairs touch.
    contact: Vec<(u32, u32)>,
    /// The pairs in contact now (a buffer swapped with `contact` every sample).
    contact_now: Vec<(u32, u32)>,
    collisions: u64,
    obstacle_contacts: u64,
    /// Per course segment: (first entry, last exit, M1 max, M1 sum, samples, broke inside).
    segments: Vec<SegmentAcc>,
    /// Sum over samples of the fraction of directed designed edges detectable in truth.
    in_view_sum: f64,
    /// Samples in which the detectable designed edges connect every UAV.
    connected_samples: u64,
    /// Union–find parents for the connectivity check (reused: no allocation per sample).
    uf: Vec<usize>,
    /// Per UAV: the range of `directed` holding its outgoing designed edges (`directed` is
    /// built UAV by UAV in `spec.neighbours` order, so each UAV's edges are contiguous).
    out_edges: Vec<std::ops::Range<usize>>,
    /// Per directed edge: detectable at the current sample. The sensor's `detectable` is a
    /// pure function of the true states, so the edge pass fills it once and the isolation pass
    /// reads it instead of asking the sensor again for the same (i, j).
    detect: Vec<bool>,
    /// Achieved vs commanded formation motion.
    follow: FollowAcc,
    /// The break rule behind `broke` / `m2_fail`.
    rule: engine::config::BreakRule,
    /// Per UAV, the law rule's need: the indices into `directed` of the neighbours its law
    /// needs, and whether it needs all of them (else any one); empty: needs none.
    law_needs: Vec<(Vec<usize>, bool)>,
    /// Per UAV: since when its law has lacked a needed neighbour.
    law_since: Vec<Option<f64>>,
    /// When every UAV last had its law's neighbours (None = some UAV lacks them now).
    law_whole_since: Option<f64>,
    /// First break under the edge rule and under the law rule.
    broke_edge_at: Option<f64>,
    broke_law_at: Option<f64>,
    /// A UAV crashed (first crash time).
    crashed_at: Option<f64>,
    crashes: u64,
    /// Whether the formation was broken (chosen rule) at the last sample.
    broken_now: bool,
    /// Segment (index) where the first break (chosen rule) began.
    break_segment: Option<usize>,
    /// The thesis-window M1: (samples, Σ, Σ², max) from `steer` on while intact.
    steer_win: (u64, f64, f64, f64),
    /// Impact speeds of every contact onset \[m/s\].
    contact_speeds: Vec<f64>,
    /// With solid UAV contacts the simulation's onsets replace the proximity count.
    uav_solid: bool,
    /// The simulation's UAV–UAV contact onsets so far (solid contacts).
    uav_solid_contacts: u64,
}

/// Speed gate of `follow_speed_ratio`: samples commanding more than this \[m/s\].
pub const FOLLOW_SPEED_GATE_MPS: f64 = 0.05;
/// Turn gate of `follow_turn_ratio`: samples commanding |u_wfz| above this \[rad/s\].
pub const FOLLOW_TURN_GATE_RPS: f64 = 0.02;

/// The formation's achieved motion between two samples of the true horizontal positions `prev`
/// and `now`, `dt` \[s\] apart: (centroid speed \[m/s\], turn rate \[rad/s\]). The turn is the
/// 2-D Kabsch (Procrustes) angle of the best-fit rotation of the centred positions,
/// atan2(Σ p×q, Σ p·q), so per step it lies in (−π, π] and the rate needs no unwrapping beyond
/// sampling faster than half a turn per period.
pub fn achieved_motion(
    prev: &[nalgebra::Vector2<f64>],
    now: &[nalgebra::Vector2<f64>],
    dt: f64,
) -> (f64, f64) {
    let n = prev.len().min(now.len());
    if n == 0 || dt <= 0.0 {
        return (f64::NAN, f64::NAN);
    }
    let centroid = |p: &[nalgebra::Vector2<f64>]| {
        p[..n].iter().fold(nalgebra::Vector2::zeros(), |a, x| a + x) / n as f64
    };
    let (c0, c1) = (centroid(prev), centroid(now));
    let (mut cross, mut dot) = (0.0, 0.0);
    for (a, b) in prev[..n].iter().zip(&now[..n]) {
        let (p, q) = (a - c0, b - c1);
        cross += p.x * q.y - p.y * q.x;
        dot += p.dot(&q);
    }
    ((c1 - c0).norm() / dt, cross.atan2(dot) / dt)
}

/// Running sums of the follow metrics over OPERATING samples.
#[derive(Clone, Debug, Default)]
pub struct FollowAcc {
    /// The previous sample's time (None before the first) and true horizontal positions.
    prev_t: Option<f64>,
    /// The previous sample's positions.
    prev: Vec<nalgebra::Vector2<f64>>,
    /// The current sample's positions (a buffer reused every sample).
    now: Vec<nalgebra::Vector2<f64>>,
    /// Samples with an achieved motion.
    samples: u64,
    /// Σ |speed achieved − speed commanded| \[m/s\].
    speed_err_sum: f64,
    /// Σ |turn rate achieved − commanded| \[rad/s\].
    turn_err_sum: f64,
    /// Over speed-gated samples: (count, Σ achieved, Σ commanded) \[m/s\].
    speed_gated: (u64, f64, f64),
    /// Over turn-gated samples: (count, Σ |achieved|, Σ |commanded|) \[rad/s\].
    turn_gated: (u64, f64, f64),
}

impl FollowAcc {
    /// One OPERATING sample at `t` of the true positions `pos` under the command
    /// (speed \[m/s\], turn rate \[rad/s\]).
    pub fn sample(
        &mut self,
        t: f64,
        pos: impl IntoIterator<Item = nalgebra::Vector2<f64>>,
        cmd: (f64, f64),
    ) {
        self.now.clear();
        self.now.extend(pos);
        if let Some(t0) = self.prev_t {
            let (v, w) = achieved_motion(&self.prev, &self.now, t - t0);
            if v.is_finite() && w.is_finite() {
                let (vc, wc) = cmd;
                self.samples += 1;
                self.speed_err_sum += (v - vc).abs();
                self.turn_err_sum += (w - wc).abs();
                if vc > FOLLOW_SPEED_GATE_MPS {
                    let g = &mut self.speed_gated;
                    *g = (g.0 + 1, g.1 + v, g.2 + vc);
                }
                if wc.abs() > FOLLOW_TURN_GATE_RPS {
                    let g = &mut self.turn_gated;
                    *g = (g.0 + 1, g.1 + w.abs(), g.2 + wc.abs());
                }
            }
        }
        self.prev_t = Some(t);
        std::mem::swap(&mut self.prev, &mut self.now);
    }

    /// The run's follow metrics: the ratios `None` where no sample passes their gate, the errors
    /// `None` without samples.
    pub fn finish(&self) -> FollowSummary {
        let ratio = |g: (u64, f64, f64)| (g.0 > 0 && g.2 > 0.0).then(|| g.1 / g.2);
        let per = |x: f64| (self.samples > 0).then(|| x / self.samples as f64);
        FollowSummary {
            speed_ratio: ratio(self.speed_gated),
            turn_ratio: ratio(self.turn_gated),
            speed_err_mps: per(self.speed_err_sum),
            turn_err_dps: per(self.turn_err_sum).map(f64::to_degrees),
        }
    }
}

/// How well the formation followed the command (the `follow_*` columns).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct FollowSummary {
    /// Time-mean achieved centroid speed / time-mean commanded speed, over samples commanding more
    /// than [`FOLLOW_SPEED_GATE_MPS`].
    pub speed_ratio: Option<f64>,
    /// Time-mean |achieved turn rate| / time-mean |u_wfz|, over samples commanding more than
    /// [`FOLLOW_TURN_GATE_RPS`].
    pub turn_ratio: Option<f64>,
    /// Time mean of |achieved − commanded| speed over every OPERATING sample \[m/s\].
    pub speed_err_mps: Option<f64>,
    /// Time mean of |achieved − commanded| turn rate over every OPERATING sample \[deg/s\].
    pub turn_err_dps: Option<f64>,
}

/// Running metrics of one course segment (all visits pooled).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentAcc {
    /// Segment name.
    pub name: String,
    /// First time the formation centre entered \[s\].
    pub t_enter_s: f64,
    /// Last time it was inside \[s\].
    pub t_exit_s: f64,
    /// M1 max inside \[m\].
    pub m1_max_m: f64,
    m1_sum: f64,
    /// Samples inside.
    pub samples: u64,
    /// A break happened while inside.
    pub broke: bool,
    /// Σ of M1 over the intact samples inside (from `steer` on, chosen break rule, no crash)
    /// \[m\].
    m1_intact_sum: f64,
    /// M1 max over the intact samples inside \[m\].
    pub m1_intact_max_m: f64,
    /// Intact samples inside.
    pub intact_samples: u64,
    /// Breaks (chosen rule; a crash counts) that began while the formation was in this segment.
    pub break_onsets: u64,
}

impl SegmentAcc {
    /// M1 time mean inside \[m\].
    pub fn m1_mean_m(&self) -> f64 {
        if self.samples > 0 {
            self.m1_sum / self.samples as f64
        } else {
            f64::NAN
        }
    }
    /// M1 time mean over the intact samples inside \[m\] (NaN without any).
    pub fn m1_intact_mean_m(&self) -> f64 {
        if self.intact_samples > 0 {
            self.m1_intact_sum / self.intact_samples as f64
        } else {
            f64::NAN
        }
    }
}

/// One break rule's outcome of a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct BreakOutcome {
    /// Broke.
    pub broke: bool,
    /// Broke and was whole again (under this rule) for T_rec before the end.
    pub recovered: bool,
    /// Time of the first break \[s\].
    pub time_s: Option<f64>,
}

impl BreakOutcome {
    /// Broke and did not recover.
    pub fn m2_fail(&self) -> bool {
        self.broke && !self.recovered
    }
}

/// The thesis-window M1 of a run (from `steer`, intact only).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SteerWindow {
    /// Maximum \[m\].
    pub max_m: f64,
    /// Time mean \[m\].
    pub mean_m: f64,
    /// Time std \[m\].
    pub std_m: f64,
    /// Samples.
    pub samples: u64,
}

/// The metrics of a finished run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MetricsSummary {
    /// Run maximum of M1 \[m\].
    pub m1_max_m: f64,
    /// Time mean of M1 \[m\].
    pub m1_mean_m: f64,
    /// Time std of M1 \[m\].
    pub m1_std_m: f64,
    /// Mean of M1 over the last 2 s \[m\].
    pub m1_final_m: f64,
    /// Number of M1 samples.
    pub m1_samples: u64,
    /// Broke.
    pub broke: bool,
    /// Recovered after breaking.
    pub recovered: bool,
    /// Time of the first break \[s\].
    pub time_to_break_s: Option<f64>,
    /// Contact onsets: UAV–UAV and UAV–obstacle.
    pub collisions: u64,
    /// Time mean of the fraction of directed designed sensing edges detectable in truth
    /// (range, FOV, occlusion) — an extra beyond the thesis's M1/M2.
    pub edges_in_view_frac: f64,
    /// Fraction of the time the detectable designed edges (either direction) connect every UAV.
    pub sensing_connected_frac: f64,
    /// Achieved vs commanded formation motion.
    pub follow: FollowSummary,
    /// Crashes (`course.contact = "crash"`).
    pub crashes: u64,
    /// The edge rule's outcome.
    pub edge: BreakOutcome,
    /// The thesis's (law) rule's outcome.
    pub law: BreakOutcome,
    /// The thesis-window M1 (None when no `steer` came or no intact sample followed it).
    pub steer: Option<SteerWindow>,
    /// Index of the segment where the first break (chosen rule) began.
    pub break_segment: Option<usize>,
}

impl MetricsAccumulator {
    /// Set up from the simulation's spec and the scenario's metric parameters.
    pub fn new(sim: &Simulation) -> Self {
        let spec = sim.spec();
        let m = &sim.config().metrics;
        let edges: Vec<(usize, usize, f64)> = spec
            .edges()
            .map(|(i, j)| (i, j, spec.desired_range(i, j)))
            .collect();
        let directed: Vec<(usize, usize, Option<f64>)> = spec
            .neighbours
            .iter()
            .enumerate()
            .flat_map(|(i, nb)| nb.iter().map(move |&j| (i, j, None)))
            .collect();
        let mut out_edges = Vec::with_capacity(spec.neighbours.len());
        let mut start = 0;
        for nb in &spec.neighbours {
            out_edges.push(start..start + nb.len());
            start += nb.len();
        }
        let detect = vec![false; directed.len()];
        let n = spec.n();
        Self {
            t_rec_s: m.t_rec_s,
            collision_d2: m.collision_distance_m * m.collision_distance_m,
            settle_s: m.settle_s,
            edges,
            directed,
            isolated_since: vec![None; n],
            whole_since: None,
            start_t: None,
            n_samples: 0,
            sum: 0.0,
            sumsq: 0.0,
            max: 0.0,
            last: VecDeque::with_capacity(256),
            last_m1: f64::NAN,
            broke_at: None,
            contact: Vec::with_capacity(4 * n),
            contact_now: Vec::with_capacity(4 * n),
            collisions: 0,
            obstacle_contacts: 0,
            segments: sim
                .world()
                .segment_names()
                .map(|name| SegmentAcc {
                    name: name.to_string(),
                    t_enter_s: f64::NAN,
                    t_exit_s: f64::NAN,
                    m1_max_m: 0.0,
                    m1_sum: 0.0,
                    samples: 0,
                    broke: false,
                    m1_intact_sum: 0.0,
                    m1_intact_max_m: 0.0,
                    intact_samples: 0,
                    break_onsets: 0,
                })
                .collect(),
            in_view_sum: 0.0,
            connected_samples: 0,
            uf: (0..n).collect(),
            out_edges,
            law_needs: law_needs(sim, &out_edges_of(&spec.neighbours), &spec.neighbours),
            law_since: vec![None; n],
            law_whole_since: None,
            broke_edge_at: None,
            broke_law_at: None,
            crashed_at: None,
            crashes: 0,
            broken_now: false,
            break_segment: None,
            steer_win: (0, 0.0, 0.0, 0.0),
            contact_speeds: Vec::new(),
            uav_solid: sim.config().course.uav_contact == engine::world::UavContact::Solid,
            uav_solid_contacts: 0,
            rule: m.break_rule,
            detect,
            follow: FollowAcc::default(),
        }
    }

    /// Impact speeds of every contact onset so far \[m/s\] (a UAV–UAV contact gives one per
    /// UAV, both at the pair's approach speed).
    pub fn contact_speeds(&self) -> &[f64] {
        &self.contact_speeds
    }

    /// Instantaneous M1 of the current true states \[m\].
    pub fn instantaneous_m1(&self, sim: &Simulation) -> f64 {
        let s = sim.states();
        self.edges
            .iter()
            .map(|&(i, j, ed)| ((s[j].pos_w - s[i].pos_w).xy().norm() - ed).abs())
            .fold(0.0, f64::max)
    }

    /// The last sampled M1 (NaN before the metrics window opens).
    pub fn last_m1(&self) -> f64 {
        self.last_m1
    }

    /// Samples the current state. Collisions count from t = 0; M1 and the break logic start once
    /// every UAV has been OPERATING (plus `settle_s`), as the thesis measured formation flight.
    pub fn sample(&mut self, sim: &Simulation) {
        let t = sim.t_s();
        let s = sim.states();
        let n = s.len();
        // Pairs in contact now, through the simulation's spatial index (work bounded by the
        // UAVs near each one, never N²); a collision is the onset of a pair's contact.
        let d = self.collision_d2.sqrt();
        self.contact_now.clear();
        for i in 0..n {
            let now = &mut self.contact_now;
            sim.for_each_near(i, d, |j| {
                if j > i && (s[j].pos_w - s[i].pos_w).norm_squared() < self.collision_d2 {
                    now.push((i as u32, j as u32));
                }
            });
        }
        self.contact_now.sort_unstable();
        for p in &self.contact_now {
            if self.contact.binary_search(p).is_err() {
                self.collisions += 1;
            }
        }
        std::mem::swap(&mut self.contact, &mut self.contact_now);
        self.obstacle_contacts = sim.obstacle_contacts();
        self.uav_solid_contacts = sim.uav_contacts();
        self.contact_speeds
            .extend(sim.contact_onsets().iter().map(|c| c.speed_mps));
        if sim.crashes() > self.crashes {
            self.crashes = sim.crashes();
            self.crashed_at.get_or_insert(t);
        }
        if self.start_t.is_none() && sim.all_have_operated() {
            self.start_t = Some(t + self.settle_s);
        }
        match self.start_t {
            Some(t0) if t >= t0 => {}
            _ => return,
        }
        self.follow
            .sample(t, s.iter().map(|st| st.pos_w.xy()), sim.formation_command());
        let m1 = self.instantaneous_m1(sim);
        self.last_m1 = m1;
        self.n_samples += 1;
        self.sum += m1;
        self.sumsq += m1 * m1;
        self.max = self.max.max(m1);
        self.last.push_back((t, m1));
        while self
            .last
            .front()
            .is_some_and(|&(tf, _)| tf < t - FINAL_WINDOW_S + 1e-9)
        {
            self.last.pop_front();
        }
        // Break / recover from the sensor's geometric detectability in truth.
        let mut whole = true;
        let mut in_view = 0usize;
        for p in self.uf.iter_mut().enumerate() {
            *p.1 = p.0;
        }
        for (e, det) in self.directed.iter_mut().zip(self.detect.iter_mut()) {
            *det = sim.detectable(e.0, e.1);
            if *det {
                e.2 = None;
                in_view += 1;
                let (a, b) = (find(&mut self.uf, e.0), find(&mut self.uf, e.1));
                self.uf[a] = b;
            } else {
                whole = false;
                let since = *e.2.get_or_insert(t);
                if t - since > self.t_rec_s && self.broke_edge_at.is_none() {
                    self.broke_edge_at = Some(t);
                }
            }
        }
        if !self.directed.is_empty() {
            self.in_view_sum += in_view as f64 / self.directed.len() as f64;
        }
        let root = find(&mut self.uf, 0);
        if (1..n).all(|i| find(&mut self.uf, i) == root) {
            self.connected_samples += 1;
        }
        for i in 0..n {
            // Some designed neighbour of i detectable: the edge pass's results for i's edges.
            let any = self.detect[self.out_edges[i].clone()].iter().any(|&d| d);
            if any {
                self.isolated_since[i] = None;
            } else {
                let since = *self.isolated_since[i].get_or_insert(t);
                if t - since > self.t_rec_s && self.broke_edge_at.is_none() {
                    self.broke_edge_at = Some(t);
                }
            }
        }
        // The thesis's rule: each UAV against the neighbours its law needs.
        let mut law_whole = true;
        for i in 0..n {
            let (need, all) = &self.law_needs[i];
            let ok = need.is_empty()
                || if *all {
                    need.iter().all(|&e| self.detect[e])
                } else {
                    need.iter().any(|&e| self.detect[e])
                };
            if ok {
                self.law_since[i] = None;
            } else {
                law_whole = false;
                let since = *self.law_since[i].get_or_insert(t);
                if t - since > self.t_rec_s && self.broke_law_at.is_none() {
                    self.broke_law_at = Some(t);
                }
            }
        }
        if let Some(tc) = self.crashed_at {
            self.broke_edge_at.get_or_insert(tc);
            self.broke_law_at.get_or_insert(tc);
        }
        let breaking_edge = self
            .directed
            .iter()
            .any(|e| e.2.is_some_and(|s0| t - s0 > self.t_rec_s))
            || self
                .isolated_since
                .iter()
                .any(|e| e.is_some_and(|s0| t - s0 > self.t_rec_s));
        let breaking = self.crashed_at.is_some()
            || match self.rule {
                engine::config::BreakRule::Edge => breaking_edge,
                engine::config::BreakRule::Law => self
                    .law_since
                    .iter()
                    .any(|e| e.is_some_and(|s0| t - s0 > self.t_rec_s)),
            };
        let onset = breaking && !self.broken_now;
        self.broken_now = breaking;
        self.broke_at = match self.rule {
            engine::config::BreakRule::Edge => self.broke_edge_at,
            engine::config::BreakRule::Law => self.broke_law_at,
        };
        // The thesis-window M1: from the first `steer` on, while intact.
        let in_window = !breaking && sim.steer_started_s().is_some_and(|t0| t >= t0);
        if in_window {
            let w = &mut self.steer_win;
            *w = (w.0 + 1, w.1 + m1, w.2 + m1 * m1, w.3.max(m1));
        }
        // Course segments, located by the teleoperator's monotonic progress along the course
        // (else by the true formation centre).
        if !self.segments.is_empty() {
            let c = sim.course_progress_point().unwrap_or_else(|| {
                s.iter()
                    .fold(nalgebra::Vector2::zeros(), |a, st| a + st.pos_w.xy())
                    / n as f64
            });
            if let Some(k) = sim.world().segment_at(&c) {
                let seg = &mut self.segments[k];
                if seg.samples == 0 {
                    seg.t_enter_s = t;
                }
                seg.t_exit_s = t;
                seg.samples += 1;
                seg.m1_sum += m1;
                seg.m1_max_m = seg.m1_max_m.max(m1);
                seg.broke |= breaking;
                if in_window {
                    seg.intact_samples += 1;
                    seg.m1_intact_sum += m1;
                    seg.m1_intact_max_m = seg.m1_intact_max_m.max(m1);
                }
                if onset {
                    seg.break_onsets += 1;
                    if self.break_segment.is_none() {
                        self.break_segment = Some(k);
                    }
                }
            }
        }
        if whole {
            self.whole_since.get_or_insert(t);
        } else {
            self.whole_since = None;
        }
        if law_whole {
            self.law_whole_since.get_or_insert(t);
        } else {
            self.law_whole_since = None;
        }
    }

    /// Whether the formation is broken at the last sample by the break rule (MODEL §9): some
    /// designed edge undetectable, or some UAV without a detectable designed neighbour, for
    /// longer than T_rec. The run's `broke` is whether this was ever true; the trace's `break`
    /// and `recover` events are its edges.
    pub fn breaking(&self, t: f64) -> bool {
        let over = |s0: &Option<f64>| s0.is_some_and(|s0| t - s0 > self.t_rec_s);
        self.directed.iter().any(|e| over(&e.2)) || self.isolated_since.iter().any(over)
    }

    /// Since when every designed edge has been detectable (None: not whole now, or the
    /// metrics window has not opened).
    pub fn whole_since(&self) -> Option<f64> {
        self.whole_since
    }

    /// T_rec of the break rule \[s\].
    pub fn t_rec_s(&self) -> f64 {
        self.t_rec_s
    }

    /// The UAV pairs (i < j) whose contact began at the last sample (a collision each).
    pub fn contact_onsets(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        // After `sample`'s swap, `contact` holds the pairs in contact now and `contact_now` those
        // of the sample before.
        self.contact
            .iter()
            .copied()
            .filter(|p| self.contact_now.binary_search(p).is_err())
    }

    /// The per-segment accumulators (visited or not).
    pub fn segments(&self) -> &[SegmentAcc] {
        &self.segments
    }

    /// Closes the run at time `t_end`.
    pub fn finish(&self, t_end: f64) -> MetricsSummary {
        let n = self.n_samples.max(1) as f64;
        let mean = if self.n_samples > 0 {
            self.sum / n
        } else {
            f64::NAN
        };
        let var = if self.n_samples > 1 {
            ((self.sumsq - self.sum * self.sum / n) / (n - 1.0)).max(0.0)
        } else {
            0.0
        };
        let fin = if self.last.is_empty() {
            f64::NAN
        } else {
            self.last.iter().map(|x| x.1).sum::<f64>() / self.last.len() as f64
        };
        // A break needs an undetectable edge, so a graph that is whole at the end became whole
        // after the break; a crash is never recovered.
        let outcome = |at: Option<f64>, whole_since: Option<f64>| BreakOutcome {
            broke: at.is_some(),
            recovered: at.is_some()
                && self.crashed_at.is_none()
                && whole_since.is_some_and(|ws| t_end - ws >= self.t_rec_s),
            time_s: at,
        };
        let edge = outcome(self.broke_edge_at, self.whole_since);
        let law = outcome(self.broke_law_at, self.law_whole_since);
        let chosen = match self.rule {
            engine::config::BreakRule::Edge => edge,
            engine::config::BreakRule::Law => law,
        };
        let (broke, recovered) = (chosen.broke, chosen.recovered);
        let (k, sum, sumsq, max) = self.steer_win;
        let steer = (k > 0).then(|| {
            let kf = k as f64;
            let var = if k > 1 {
                ((sumsq - sum * sum / kf) / (kf - 1.0)).max(0.0)
            } else {
                0.0
            };
            SteerWindow {
                max_m: max,
                mean_m: sum / kf,
                std_m: var.sqrt(),
                samples: k,
            }
        });
        MetricsSummary {
            m1_max_m: if self.n_samples > 0 {
                self.max
            } else {
                f64::NAN
            },
            m1_mean_m: mean,
            m1_std_m: var.sqrt(),
            m1_final_m: fin,
            m1_samples: self.n_samples,
            broke,
            recovered,
            edges_in_view_frac: if self.n_samples > 0 && !self.directed.is_empty() {
                self.in_view_sum / self.n_samples as f64
            } else {
                f64::NAN
            },
            sensing_connected_frac: if self.n_samples > 0 {
                self.connected_samples as f64 / self.n_samples as f64
            } else {
                f64::NAN
            },
            time_to_break_s: chosen.time_s,
            collisions: if self.uav_solid {
                self.uav_solid_contacts + self.obstacle_contacts
            } else {
                self.collisions + self.obstacle_contacts
            },
            follow: self.follow.finish(),
            crashes: self.crashes,
            edge,
            law,
            steer,
            break_segment: self.break_segment,
        }
    }
}

/// Per UAV, the range of `directed` holding its outgoing designed edges.
fn out_edges_of(neighbours: &[Vec<usize>]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::with_capacity(neighbours.len());
    let mut start = 0;
    for nb in neighbours {
        out.push(start..start + nb.len());
        start += nb.len();
    }
    out
}

/// The law rule's needs (see [`MetricsAccumulator`]'s `law_needs`): in leader-follower a
/// follower needs its upstream neighbours (the lost-leader trigger's, all of them under
/// `lost_leader_trigger = "any"`, one under `"all"`) and the leader none; in the virtual
/// structure every UAV needs any one of its designed neighbours.
fn law_needs(
    sim: &Simulation,
    out_edges: &[std::ops::Range<usize>],
    neighbours: &[Vec<usize>],
) -> Vec<(Vec<usize>, bool)> {
    let cfg = sim.config();
    let lf = cfg.steering.mode == engine::config::SteeringMode::LeaderFollower;
    let all = cfg.steering.lost_leader_trigger == engine::control::steering::LostLeaderTrigger::Any;
    (0..neighbours.len())
        .map(|i| {
            let edges = out_edges[i].clone();
            if lf {
                let up = sim.upstream(i);
                let need = edges
                    .filter(|&e| up.contains(&neighbours[i][e - out_edges[i].start]))
                    .collect();
                (need, all)
            } else {
                (edges.collect(), false)
            }
        })
        .collect()
}

/// Union–find root with path halving.
fn find(p: &mut [usize], mut i: usize) -> usize {
    while p[i] != i {
        p[i] = p[p[i]];
        i = p[i];
    }
    i
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    /// A square of four UAVs about `c`, turned by `a` \[rad\].
    fn square(c: Vector2<f64>, a: f64) -> Vec<Vector2<f64>> {
        (0..4)
            .map(|k| {
                let b = a + k as f64 * std::f64::consts::FRAC_PI_2;
                c + 1.2 * Vector2::new(b.cos(), b.sin())
            })
            .collect()
    }

    #[test]
    fn rigid_motion_recovers_centroid_speed_and_turn_rate() {
        let (v, w, dt) = (Vector2::new(0.5, -0.2), 0.3, 0.02);
        for k in 0..200 {
            let t = k as f64 * dt;
            let prev = square(v * t, w * t);
            let now = square(v * (t + dt), w * (t + dt));
            let (speed, turn) = achieved_motion(&prev, &now, dt);
            assert!((speed - v.norm()).abs() < 1e-9, "speed {speed}");
            assert!((turn - w).abs() < 1e-9, "turn {turn}");
        }
        // Clockwise turns come out negative.
        let (_, turn) = achieved_motion(&square(v, 0.0), &square(v, -0.01), 0.02);
        assert!((turn + 0.5).abs() < 1e-9, "turn {turn}");
    }

    #[test]
    fn a_formation_that_follows_exactly_has_ratios_of_one() {
        let (v, w, dt) = (Vector2::new(1.0, 0.0), 0.6, 0.02);
        let mut acc = FollowAcc::default();
        for k in 0..100 {
            let t = k as f64 * dt;
            acc.sample(t, square(v * t, w * t), (v.norm(), w));
        }
        let s = acc.finish();
        assert!((s.speed_ratio.unwrap() - 1.0).abs() < 1e-9, "{s:?}");
        assert!((s.turn_ratio.unwrap() - 1.0).abs() < 1e-9, "{s:?}");
        assert!(s.speed_err_mps.unwrap() < 1e-9 && s.turn_err_dps.unwrap() < 1e-6);
    }

    #[test]
    fn a_formation_that_stays_still_under_a_command_has_ratios_of_zero() {
        let mut acc = FollowAcc::default();
        for k in 0..100 {
            acc.sample(
                k as f64 * 0.02,
                square(Vector2::new(3.0, 1.0), 0.4),
                (1.0, 0.6),
            );
        }
        let s = acc.finish();
        assert!(s.speed_ratio.unwrap().abs() < 1e-9, "{s:?}");
        assert!(s.turn_ratio.unwrap().abs() < 1e-9, "{s:?}");
        assert!((s.speed_err_mps.unwrap() - 1.0).abs() < 1e-9);
        assert!((s.turn_err_dps.unwrap() - 0.6f64.to_degrees()).abs() < 1e-6);
    }

    #[test]
    fn without_a_command_above_the_gates_the_ratios_are_null() {
        let mut acc = FollowAcc::default();
        for k in 0..10 {
            acc.sample(k as f64 * 0.02, square(Vector2::zeros(), 0.0), (0.01, 0.0));
        }
        let s = acc.finish();
        assert_eq!((s.speed_ratio, s.turn_ratio), (None, None));
        assert!(s.speed_err_mps.is_some());
        assert_eq!(FollowAcc::default().finish(), FollowSummary::default());
    }
}
