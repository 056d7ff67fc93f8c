//! Neighbour relative-pose tracker, thesis §4.2.1 Eqs 4.4–4.5 (L3489–3700) and §5.1.1.2
//! Eqs 5.1–5.2 (L4457); track management after §5.1.2.3 (L5920). MODEL §4.
//!
//! One independent linear Kalman filter per neighbour ID on `[x_ij (3), v_ij (3), ψ_ij]` in
//! the observer's flying frame L_i, with `x_ij = R_ψiᵀ (p_j − p_i)`, `v_ij = R_ψiᵀ (v_j − v_i)`
//! (the world relative velocity expressed in L_i) and `ψ_ij = ψ_j − ψ_i`. Differentiating in the
//! frame that turns with Ω = (0, 0, ψ̇_i):
//!
//! `ẋ_ij = v_ij − Ω × x_ij`, `v̇_ij = a_j − a_i − Ω × v_ij`, `ψ̇_ij = ψ̇_j − ψ̇_i`,
//!
//! with the neighbour's own motion (`a_j`, `ψ̇_j`) as process noise. The printed Eq 4.4
//! (L3630) adds `x_ij × Ω` without Δt; the kinematics above (a rotation by −ψ̇_i Δt per step,
//! `dβ_ij/dt = −ψ̇_i` for a static neighbour, MODEL §0) is what is implemented and tested.
//!
//! Delayed measurements (camera ≈ 150 ms, §7.1.1.2, L8852) are fused at arrival with a measurement
//! model referred to the current state instead of as if current: the capture-frame position is
//! turned into the current frame with the observer's yaw change since capture (a small ring
//! buffer of the integrated gyro yaw), and the neighbour's relative motion over the delay is
//! accounted for in `H = [I, −d·I, 0]` (`x_cap ≈ x_now − d·v_now`). The thesis fused its
//! measurements as they came (§5.1.1.2); `compensate_delay = false` reproduces that.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::kalman;
use crate::issue::{Checks, ConfigIssue};
use crate::math::{rot2, wrap_pi};
use crate::sensors::RelMeasurement;

/// Tuning and track management of the neighbour tracker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Process noise covering the neighbour's own (unknown) acceleration and the observer's
    /// ego-acceleration error: continuous white acceleration of amplitude spectral density
    /// this value [m/s²/√Hz], i.e. the 1σ relative-velocity drift after 1 s. \[chosen\] 0.5:
    /// the trade-off between lag and velocity noise (the thesis notes that position noise
    /// turns into large velocity fluctuations, §5.1.1.2). With the camera's ≈ 0.15 m at
    /// 20 Hz it gives a steady-state velocity std ≈ 0.3 m/s and a bandwidth ≈ 4 rad/s; with
    /// an ideal 3 cm sensor at 40 Hz ≈ 0.18 m/s and ≈ 10 rad/s. Formation manoeuvres change a
    /// neighbour's velocity by ≲ 1 m/s (the command saturation) over a few seconds.
    /// Domain: (0, 1000].
    pub rel_accel_std_mps2: f64,
    /// Random walk of ψ_ij [deg/√s] (1σ change after 1 s), covering the neighbour's own yaw
    /// rate. \[chosen\] 30: formation rotations run at up to 0.6 rad/s ≈ 34 °/s (§7.2.4).
    /// Domain: (0, 1e4].
    pub rel_yaw_rate_std_dps: f64,
    /// Drop a track after this long without a fused measurement \[s\]. \[chosen\] 0.5 s: the
    /// thesis flags 100 ms without data (Fig 7.26, L10913) — one or two missed camera frames
    /// at 17–20 Hz — which is a warning, not a loss; 0.5 s (≈ 10 missed frames) rides through
    /// short occlusions while the coasted position stays within ≈ 0.15 m for a neighbour
    /// accelerating at 1 m/s² (a·t²/2 = 0.125 m), small against the 1.5–1.7 m spacing.
    /// Domain: (0, 3600].
    pub timeout_s: f64,
    /// Velocity std of a newly initialised track [m/s]. \[chosen\] 1.0: the command saturation.
    /// Domain: (0, 1000].
    pub init_vel_std_mps: f64,
    /// ψ_ij std of a new track whose sensor gives no ψ_ij \[deg\]. \[chosen\] 180: unknown.
    /// Domain: (0, 1e4].
    pub init_yaw_std_deg: f64,
    /// Optional χ² gate on the 3-D position innovation (NIS); `None` = accept all. \[chosen\]
    /// `None`: the thesis describes no gate and both sensors deliver IDs; e.g. 16.27 (3 dof,
    /// 99.9 %) rejects outliers.
    /// Domain: (0, 1e6] when set.
    pub gate_chi2: Option<f64>,
    /// Compensate the measurement delay (observer yaw since capture and relative motion).
    /// Beyond the thesis (docs/DEPARTURES.md): `true` by default; `false` fuses measurements as
    /// if current, like the thesis (§5.1.1.2, Eq 5.2), and every thesis-reproduction scenario
    /// sets it (docs/DEPARTURES.md).
    pub compensate_delay: bool,
    /// Lost mode (§5.1.1.2, L4605): a track dropped by the timeout is remembered this much longer
    /// \[s\], and a measurement without an ID ([`UNIDENTIFIED`](crate::sensors::UNIDENTIFIED)) close to it re-acquires it; the
    /// track then keeps accepting ID-less measurements until one with its ID arrives ("the
    /// situation returns to normal as soon the ID initialization is finalized"). 0 disables it.
    /// \[chosen\] 3.0 s: the camera forgets a marker 1 s after losing it and then needs ≈ 2–3.5 s
    /// to decode its ID again (> 5 pulse intervals, §5.1.1.1, L4443); without the lost mode a
    /// neighbour that left the FOV for ≈ 1 s is missing for 3–4.5 s. Over 3 s a neighbour that
    /// holds its formation slot stays near its last relative position, which is what a remembered
    /// track assumes (it turns with the own yaw but is not coasted with a velocity estimate that
    /// has gone stale).
    /// Domain: [0, 3600].
    pub lost_mode_s: f64,
    /// "Sufficiently close" (§5.1.1.2, L4611): an ID-less measurement re-acquires or updates a lost
    /// track only within this distance of the track's estimate \[m\], and only if no other track is
    /// as close. \[chosen\] 0.5 m: a third of the 1.5 m formation spacing, so a neighbour holding
    /// its slot is never taken for another.
    /// Domain: [0, 100].
    pub lost_gate_m: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        Self {
            rel_accel_std_mps2: 0.5,
            rel_yaw_rate_std_dps: 30.0,
            timeout_s: 0.5,
            init_vel_std_mps: 1.0,
            init_yaw_std_deg: 180.0,
            gate_chi2: None,
            compensate_delay: true,
            lost_mode_s: 3.0,
            lost_gate_m: 0.5,
        }
    }
}

impl TrackerConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `estimation.tracker`): each key's domain (its doc comment).
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        c.positive(
            "rel_accel_std_mps2",
            self.rel_accel_std_mps2,
            1.0e3,
            "a spectral density",
        );
        c.positive(
            "rel_yaw_rate_std_dps",
            self.rel_yaw_rate_std_dps,
            1.0e4,
            "a random walk in deg/√s",
        );
        c.positive("timeout_s", self.timeout_s, 3600.0, "a time in s");
        c.positive(
            "init_vel_std_mps",
            self.init_vel_std_mps,
            1.0e3,
            "a σ in m/s",
        );
        c.positive(
            "init_yaw_std_deg",
            self.init_yaw_std_deg,
            1.0e4,
            "a σ in degrees",
        );
        if let Some(g) = self.gate_chi2 {
            c.positive("gate_chi2", g, 1.0e6, "a χ² threshold (or leave it out)");
        }
        c.within("lost_mode_s", self.lost_mode_s, 0.0, 3600.0, "a time in s");
        c.within(
            "lost_gate_m",
            self.lost_gate_m,
            0.0,
            100.0,
            "a distance in m",
        );
        c.finish()
    }
}

/// State index of the relative position (3).
const IX: usize = 0;
/// State index of the relative velocity (3).
const IV: usize = 3;
/// State index of ψ_ij.
const IPSI: usize = 6;

/// One neighbour's filter.
#[derive(Clone, Copy, Debug)]
pub struct Track {
    /// State `[x_ij (3), v_ij (3), ψ_ij]` in L_i [m, m/s, rad].
    pub x: SVector<f64, 7>,
    /// State covariance.
    pub p: SMatrix<f64, 7, 7>,
    /// Time of the last fused measurement (arrival time) \[s\].
    pub last_update_s: f64,
    /// Measurements fused since the last (re-)initialisation.
    pub n_updates: u32,
    /// False for a never-seen or dropped neighbour.
    pub active: bool,
    /// In lost mode (§5.1.1.2, L4605): dropped but remembered (inactive), or re-acquired from
    /// measurements without an ID and not yet confirmed by one with it (active).
    pub lost_mode: bool,
}

impl Track {
    const EMPTY: Track = Track {
        x: SVector::<f64, 7>::from_array_storage(nalgebra::ArrayStorage([[0.0; 7]; 1])),
        p: SMatrix::<f64, 7, 7>::from_array_storage(nalgebra::ArrayStorage([[0.0; 7]; 7])),
        last_update_s: f64::NEG_INFINITY,
        n_updates: 0,
        active: false,
        lost_mode: false,
    };

    /// Estimated relative position `x_ij` in L_i \[m\].
    #[inline]
    pub fn rel_pos_l(&self) -> Vector3<f64> {
        Vector3::new(self.x[IX], self.x[IX + 1], self.x[IX + 2])
    }

    /// Estimated relative velocity `v_ij` (world relative velocity expressed in L_i) [m/s].
    #[inline]
    pub fn rel_vel_l(&self) -> Vector3<f64> {
        Vector3::new(self.x[IV], self.x[IV + 1], self.x[IV + 2])
    }

    /// Estimated relative yaw `ψ_ij` in (−π, π] \[rad\].
    #[inline]
    pub fn rel_yaw(&self) -> f64 {
        self.x[IPSI]
    }

    /// Covariance of the relative position \[m²\].
    #[inline]
    pub fn rel_pos_cov_l(&self) -> Matrix3<f64> {
        self.p.fixed_view::<3, 3>(IX, IX).into_owned()
    }
}

/// Discretised process noise of one prediction step (isotropic per axis).
struct CvNoise {
    xx: f64,
    xv: f64,
    vv: f64,
    psi: f64,
}

/// `P ← F P Fᵀ + Q` for `F = Rot(−Δψ)·A` (A: constant velocity, `x += v·dt`; Rot: the x-y
/// rotation of position and velocity with `c = cos(−Δψ)`, `s = sin(−Δψ)`), exploiting the
/// structure: row/column operations instead of two dense 7×7 products (≈ 6× fewer flops).
/// Q is isotropic in x-y, so it commutes with the rotation and is added last.
#[inline]
fn predict_cov_cv_rot(p: &mut SMatrix<f64, 7, 7>, dt: f64, c: f64, s: f64, q: &CvNoise) {
    // A P Aᵀ: rows x += dt·rows v, then columns x += dt·columns v.
    for k in 0..3 {
        for j in 0..7 {
            p[(IX + k, j)] += dt * p[(IV + k, j)];
        }
    }
    for k in 0..3 {
        for i in 0..7 {
            p[(i, IX + k)] += dt * p[(i, IV + k)];
        }
    }
    // Rot (A P Aᵀ) Rotᵀ: rotate the (x, y) row pairs, then the column pairs.
    for base in [IX, IV] {
        for j in 0..7 {
            let (a, b) = (p[(base, j)], p[(base + 1, j)]);
            p[(base, j)] = c * a - s * b;
            p[(base + 1, j)] = s * a + c * b;
        }
    }
    for base in [IX, IV] {
        for i in 0..7 {
            let (a, b) = (p[(i, base)], p[(i, base + 1)]);
            p[(i, base)] = c * a - s * b;
            p[(i, base + 1)] = s * a + c * b;
        }
    }
    for k in 0..3 {
        p[(IX + k, IX + k)] += q.xx;
        p[(IX + k, IV + k)] += q.xv;
        p[(IV + k, IX + k)] += q.xv;
        p[(IV + k, IV + k)] += q.vv;
    }
    p[(IPSI, IPSI)] += q.psi;
    kalman::symmetrize(p);
}

/// The Eq 4.5 position update with `H = [I₃, −d·I₃, 0]`, written out so that no 7×7 product
/// with the mostly-zero H is formed: `P Hᵀ = P[:, x] − d·P[:, v]`, `S = H P Hᵀ + R`,
/// `K = P Hᵀ S⁻¹`, `P ← P − K (P Hᵀ)ᵀ` (symmetric form, as [`kalman::update_innov`]).
#[inline]
fn update_pos_delayed(
    x: &mut SVector<f64, 7>,
    p: &mut SMatrix<f64, 7, 7>,
    d: f64,
    innov: &Vector3<f64>,
    r: &Matrix3<f64>,
    gate: Option<f64>,
    psi_free: bool,
) -> kalman::UpdateOutcome {
    use kalman::UpdateOutcome;
    let pht: SMatrix<f64, 7, 3> =
        p.fixed_columns::<3>(IX).into_owned() - p.fixed_columns::<3>(IV) * d;
    let s = pht.fixed_rows::<3>(IX) - pht.fixed_rows::<3>(IV) * d + r;
    let Some(s_inv) = s.try_inverse() else {
        return UpdateOutcome::Singular;
    };
    let si_nu = s_inv * innov;
    let nis = innov.dot(&si_nu);
    if !nis.is_finite() {
        return UpdateOutcome::Singular;
    }
    if let Some(g) = gate
        && nis > g
    {
        return UpdateOutcome::Rejected { nis };
    }
    *x += pht * si_nu;
    let k = pht * s_inv;
    // With ψ_ij uncorrelated (`psi_free`, see [`psi_decoupled`]) its row of `pht` is zero, so the
    // ψ column of P would only have zeros subtracted: it is left as it is; its row lies below
    // the diagonal of every other column, where nothing is kept, so it is not computed either.
    if psi_free {
        sub_gain_outer::<IPSI>(p, &k, &pht);
    } else {
        sub_gain_outer::<7>(p, &k, &pht);
    }
    UpdateOutcome::Applied { nis }
}

/// `P −= K phtᵀ` on the leading `N × N` block, upper triangle then mirrored (the result is
/// symmetric). Each column is computed over its `N` rows (a fixed-length loop the compiler
/// turns into vector operations, with the same per-entry arithmetic) and only its upper part is
/// kept: the entries below the diagonal may already hold mirrored values and are discarded. The
/// mirror writes only touch entries below the diagonal, so every kept entry reads the original P.
#[inline(always)]
fn sub_gain_outer<const N: usize>(
    p: &mut SMatrix<f64, 7, 7>,
    k: &SMatrix<f64, 7, 3>,
    pht: &SMatrix<f64, 7, 3>,
) {
    for j in 0..N {
        let (a0, a1, a2) = (pht[(j, 0)], pht[(j, 1)], pht[(j, 2)]);
        let mut col = [0.0; N];
        for (i, v) in col.iter_mut().enumerate() {
            *v = p[(i, j)] - (k[(i, 0)] * a0 + k[(i, 1)] * a1 + k[(i, 2)] * a2);
        }
        for (i, &v) in col.iter().enumerate().take(j + 1) {
            p[(i, j)] = v;
            p[(j, i)] = v;
        }
    }
}

/// True when ψ_ij is uncorrelated with position and velocity in `p` (its off-diagonal column
/// is exactly zero). It always is: a track starts with a block-diagonal P, the prediction
/// (`predict_cov_cv_rot`) and the position update (`H = [I, −d·I, 0]`) never couple ψ_ij, and
/// the ψ_ij update only changes `P_ψψ`. It is still checked at run time so that a future
/// coupling falls back to the full updates instead of silently dropping terms.
#[inline]
fn psi_decoupled(p: &SMatrix<f64, 7, 7>) -> bool {
    (0..IPSI).all(|a| p[(a, IPSI)] == 0.0)
}

/// The ψ_ij update of Eq 4.5 (`H = e_ψ`, variance `r`) for a `psi_decoupled`, exactly
/// symmetric P: [`kalman::update_component`] reduced to what it changes. Its gain is zero
/// outside ψ, so `P − K Phᵀ` subtracts zeros from every other entry and the symmetrisation
/// averages two equal values: those entries keep their value (an exactly-zero entry could at
/// most change the sign of its zero) and are not touched. The state gets the same
/// `x += K ν` as the full update (the zero gains included, for the same bits).
#[inline]
fn update_yaw_decoupled(x: &mut SVector<f64, 7>, p: &mut SMatrix<f64, 7, 7>, innov: f64, r: f64) {
    let ph = p[(IPSI, IPSI)];
    let s = ph + r;
    if !(s > 0.0 && s.is_finite()) {
        return;
    }
    for a in 0..7 {
        x[a] += p[(a, IPSI)] / s * innov;
    }
    p[(IPSI, IPSI)] -= ph / s * ph;
}

/// `Rot v` for `Rot = [[c, −s, 0], [s, c, 0], [0, 0, 1]]` (the capture frame → current frame
/// turn of [`NeighbourTracker::measurement_now`]), over Rot's non-zero entries only. Each entry is the
/// dense product's sum in the same order with the exact `0·v` terms left out, so it has the
/// dense value; only an entry that is exactly zero could differ, in the sign of the zero.
#[inline]
fn rot_z_vec(c: f64, s: f64, v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(c * v.x - s * v.y, s * v.x + c * v.y, v.z)
}

/// `Rot R Rotᵀ` for the `Rot` of [`rot_z_vec`], as the dense `(Rot R) Rotᵀ` without its `0·x`
/// and `1·x` terms (same values, see there): `T = Rot R` turns rows 0 and 1, then `T Rotᵀ`
/// turns columns 0 and 1; row and column 2 pass through.
#[inline]
fn rot_z_cov(c: f64, s: f64, r: &Matrix3<f64>) -> Matrix3<f64> {
    let t = |j: usize| {
        (
            c * r[(0, j)] - s * r[(1, j)],
            s * r[(0, j)] + c * r[(1, j)],
            r[(2, j)],
        )
    };
    let (t0, t1, t2) = (t(0), t(1), t(2));
    // Rows of T: (tk.0 = T_0k, tk.1 = T_1k, tk.2 = T_2k) hold column k.
    let row = |i0: f64, i1: f64, i2: f64| [i0 * c - i1 * s, i0 * s + i1 * c, i2];
    let u0 = row(t0.0, t1.0, t2.0);
    let u1 = row(t0.1, t1.1, t2.1);
    let u2 = row(t0.2, t1.2, t2.2);
    Matrix3::new(
        u0[0], u0[1], u0[2], u1[0], u1[1], u1[2], u2[0], u2[1], u2[2],
    )
}

/// Length of the own-yaw history used for delay compensation: 32 steps = 0.8 s at 40 Hz,
/// well beyond the camera's 150 ms.
const HISTORY: usize = 32;

/// One filter per neighbour the UAV may track — its designed neighbours (MODEL §7: only they
/// enter the laws, and `capture` delivers only theirs) — allocated once at construction. Storage
/// is sparse: a UAV of a 1000-UAV lattice keeps its 6 tracks, not 1000, so memory grows as the
/// number of designed edges rather than N².
#[derive(Clone, Debug)]
pub struct NeighbourTracker {
    /// The trackable neighbour IDs, ascending; `tracks[k]` is the filter of `ids[k]`.
    ids: Vec<usize>,
    tracks: Vec<Track>,
    /// Slots (indices into `tracks`) of the active tracks: predict visits only these, so its
    /// cost scales with the neighbours in range rather than with the formation size.
    active_ids: Vec<usize>,
    /// Slots of the dropped tracks still remembered in lost mode.
    lost_ids: Vec<usize>,
    lost_mode_s: f64,
    lost_gate_m: f64,
    q_a: f64,
    q_psi: f64,
    timeout_s: f64,
    init_vel_var: f64,
    init_yaw_var: f64,
    gate: Option<f64>,
    compensate_delay: bool,
    /// Integrated gyro yaw since construction [rad] (not wrapped: only differences are used).
    psi_cum: f64,
    /// Ring buffer of (time, psi_cum) after each predict.
    hist: [(f64, f64); HISTORY],
    hist_head: usize,
    hist_len: usize,
    /// +1 normally; −1 flips the Ω term (test-only control that the sign test can fail).
    omega_sign: f64,
    /// The last capture time turned into the current frame and its `(dpsi, sin(−dpsi),
    /// cos(−dpsi))`: the measurements of one capture (every neighbour seen in it) arrive
    /// together and share the yaw change, so the history look-up and the sin/cos are done once
    /// per capture. Only `predict` moves the history; it clears this (NaN never matches).
    now_cache: (f64, f64, f64, f64),
}

impl NeighbourTracker {
    /// A tracker for neighbour IDs `0..n_ids`, all inactive.
    pub fn new(p: &TrackerConfig, n_ids: usize) -> Self {
        let ids: Vec<usize> = (0..n_ids).collect();
        Self::for_ids(p, &ids)
    }

    /// A tracker for the neighbour IDs `ids` (e.g. the designed neighbours), all inactive; a
    /// measurement of any other ID is not used.
    pub fn for_ids(p: &TrackerConfig, ids: &[usize]) -> Self {
        let mut ids = ids.to_vec();
        ids.sort_unstable();
        ids.dedup();
        let n_ids = ids.len();
        Self {
            ids,
            tracks: vec![Track::EMPTY; n_ids],
            active_ids: Vec::with_capacity(n_ids),
            lost_ids: Vec::with_capacity(n_ids),
            lost_mode_s: p.lost_mode_s,
            lost_gate_m: p.lost_gate_m,
            q_a: p.rel_accel_std_mps2.powi(2),
            q_psi: p.rel_yaw_rate_std_dps.to_radians().powi(2),
            timeout_s: p.timeout_s,
            init_vel_var: p.init_vel_std_mps.powi(2),
            init_yaw_var: p.init_yaw_std_deg.to_radians().powi(2),
            gate: p.gate_chi2,
            compensate_delay: p.compensate_delay,
            psi_cum: 0.0,
            hist: [(f64::NEG_INFINITY, 0.0); HISTORY],
            hist_head: 0,
            hist_len: 0,
            omega_sign: 1.0,
            now_cache: (f64::NAN, 0.0, 0.0, 1.0),
        }
    }

    /// Eq 4.4 prediction over `dt` to time `t_s`: constant relative velocity minus the own
    /// ego-acceleration `a_i` (in L_i at the step start, e.g.
    /// [`SelfStateEstimator::ego_accel_l`](super::self_state::SelfStateEstimator::ego_accel_l)),
    /// plus the rotation by the own yaw rate: `ẋ_ij = v_ij − Ω × x_ij`,
    /// `v̇_ij = −a_i − Ω × v_ij`, `ψ_ij ← ψ_ij − ψ̇_i Δt`. Exact for constant ψ̇_i over the step:
    /// integrate in the start frame, then re-express in the end frame (rotation by −ψ̇_i Δt).
    /// Also drops tracks without a measurement for longer than the timeout (`active = false`);
    /// with the lost mode they are remembered (held in place, turned by the own yaw) until
    /// `lost_mode_s` later.
    pub fn predict(&mut self, dt: f64, ego_accel_l: &Vector3<f64>, yaw_rate: f64, t_s: f64) {
        let dpsi = yaw_rate * dt;
        let dpsi_xv = self.omega_sign * dpsi;
        // The ego-acceleration is body-fixed: over the step it turns by +ψ̇ s in the start
        // frame, so its mean direction is at +Δψ/2.
        let a_h = rot2(0.5 * dpsi_xv, &ego_accel_l.xy());
        let a = Vector3::new(a_h.x, a_h.y, ego_accel_l.z);
        let (s, c) = (-dpsi_xv).sin_cos();
        let dt2 = dt * dt;

        // Continuous white relative acceleration (per axis: [dt³/3, dt²/2; dt²/2, dt]).
        let qn = CvNoise {
            xx: self.q_a * dt2 * dt / 3.0,
            xv: self.q_a * dt2 / 2.0,
            vv: self.q_a * dt,
            psi: self.q_psi * dt,
        };

        let timeout = self.timeout_s;
        let mut k = 0;
        while k < self.active_ids.len() {
            let tr = &mut self.tracks[self.active_ids[k]];
            if t_s - tr.last_update_s > timeout {
                tr.active = false;
                let id = self.active_ids.swap_remove(k);
                tr.lost_mode = self.lost_mode_s > 0.0;
                if tr.lost_mode {
                    self.lost_ids.push(id);
                }
                continue;
            }
            k += 1;
            let x = tr.rel_pos_l() + tr.rel_vel_l() * dt - a * (0.5 * dt2);
            let v = tr.rel_vel_l() - a * dt;
            let xh = rot2(-dpsi_xv, &x.xy());
            let vh = rot2(-dpsi_xv, &v.xy());
            tr.x = SVector::<f64, 7>::from([
                xh.x,
                xh.y,
                x.z,
                vh.x,
                vh.y,
                v.z,
                wrap_pi(tr.x[IPSI] - dpsi),
            ]);
            predict_cov_cv_rot(&mut tr.p, dt, c, s, &qn);
        }
        let forget = timeout + self.lost_mode_s;
        let mut k = 0;
        while k < self.lost_ids.len() {
            let tr = &mut self.tracks[self.lost_ids[k]];
            if t_s - tr.last_update_s > forget {
                tr.lost_mode = false;
                self.lost_ids.swap_remove(k);
                continue;
            }
            k += 1;
            // Held in place in the world's horizontal directions: only the own yaw turns it.
            let xh = rot2(-dpsi_xv, &tr.rel_pos_l().xy());
            tr.x[IX] = xh.x;
            tr.x[IX + 1] = xh.y;
            tr.x[IPSI] = wrap_pi(tr.x[IPSI] - dpsi);
        }

        self.psi_cum += dpsi;
        self.now_cache.0 = f64::NAN;
        self.hist[self.hist_head] = (t_s, self.psi_cum);
        self.hist_head = (self.hist_head + 1) % HISTORY;
        self.hist_len = (self.hist_len + 1).min(HISTORY);
    }

    /// Integrated own yaw at time `t` from the history (linear interpolation; clamped to the
    /// oldest entry, and to the current value for `t` at or after the last predict).
    fn psi_at(&self, t: f64) -> f64 {
        let mut newer = None::<(f64, f64)>;
        for k in 0..self.hist_len {
            let idx = (self.hist_head + HISTORY - 1 - k) % HISTORY;
            let (te, pe) = self.hist[idx];
            if te <= t {
                return match newer {
                    None => pe,
                    Some((tn, pn)) => pe + (pn - pe) * (t - te) / (tn - te),
                };
            }
            newer = Some((te, pe));
        }
        newer.map_or(self.psi_cum, |(_, p)| p)
    }

    /// Eq 4.5 update of track `m.target` with the measured position (and ψ_ij when given),
    /// using the sensor's covariance. A dropped or never-seen track is (re-)initialised from
    /// the measurement. A measurement without an ID goes to the lost mode (see
    /// [`TrackerConfig::lost_mode_s`]). Returns true if the measurement was used (false: unknown
    /// ID, no lost track close to an ID-less measurement, gated out, or numerically singular).
    pub fn update(&mut self, m: &RelMeasurement, t_s: f64) -> bool {
        if !m.is_identified() {
            return self.update_lost(m, t_s);
        }
        match self.slot(m.target) {
            Some(k) => self.fuse(k, m, t_s, false),
            None => false,
        }
    }

    /// Delay `d` and the capture-time measurement turned into the current frame: position,
    /// covariance and ψ_ij.
    fn measurement_now(
        &mut self,
        m: &RelMeasurement,
        t_s: f64,
    ) -> (f64, Vector3<f64>, Matrix3<f64>, Option<f64>) {
        let (d, dpsi, s, c) = if self.compensate_delay {
            let d = (t_s - m.t_capture_s).max(0.0);
            let (t_cap, dpsi, s, c) = self.now_cache;
            if t_cap == m.t_capture_s {
                (d, dpsi, s, c)
            } else {
                let dpsi = self.psi_cum - self.psi_at(m.t_capture_s);
                // Capture frame → current frame.
                let (s, c) = (-dpsi).sin_cos();
                self.now_cache = (m.t_capture_s, dpsi, s, c);
                (d, dpsi, s, c)
            }
        } else {
            let (s, c) = (-0.0f64).sin_cos();
            (0.0, 0.0, s, c)
        };
        (
            d,
            rot_z_vec(c, s, &m.rel_pos_l),
            rot_z_cov(c, s, &m.cov_pos_l),
            m.rel_yaw.map(|y| wrap_pi(y - dpsi)),
        )
    }

    /// Lost mode (§5.1.1.2, L4605): an ID-less measurement updates (active) or re-acquires
    /// (remembered) the one lost-mode track within `lost_gate_m` of it, provided no other track,
    /// lost or not, is within the gate too (then it may be either, and is not used).
    fn update_lost(&mut self, m: &RelMeasurement, t_s: f64) -> bool {
        if self.lost_mode_s <= 0.0 {
            return false;
        }
        let (d, z, _, _) = self.measurement_now(m, t_s);
        let mut hit = None;
        let mut n_hits = 0;
        for &id in self.active_ids.iter().chain(self.lost_ids.iter()) {
            let tr = &self.tracks[id];
            // Where the track expects the capture (a remembered track holds still).
            let expected = if tr.active {
                tr.rel_pos_l() - tr.rel_vel_l() * d
            } else {
                tr.rel_pos_l()
            };
            if (z - expected).norm() <= self.lost_gate_m {
                n_hits += 1;
                hit = Some(id);
            }
        }
        match hit {
            Some(id) if n_hits == 1 && self.tracks[id].lost_mode => self.fuse(id, m, t_s, true),
            _ => false,
        }
    }

    /// The slot of neighbour `id`, if it is trackable.
    #[inline]
    fn slot(&self, id: usize) -> Option<usize> {
        self.ids.binary_search(&id).ok()
    }

    /// Fuses `m` into track slot `id` (initialising it if inactive); `lost` = the measurement came
    /// without an ID, so the track stays in lost mode; with an ID it leaves it.
    fn fuse(&mut self, id: usize, m: &RelMeasurement, t_s: f64, lost: bool) -> bool {
        let was_active = self.tracks[id].active;
        let (d, z, r, yaw_meas) = self.measurement_now(m, t_s);
        let tr = &mut self.tracks[id];
        if !was_active {
            let mut x = SVector::<f64, 7>::zeros();
            let mut p = SMatrix::<f64, 7, 7>::zeros();
            x.fixed_rows_mut::<3>(IX).copy_from(&z);
            // Unknown velocity over the delay adds d²·σ_v² to the position uncertainty.
            p.fixed_view_mut::<3, 3>(IX, IX)
                .copy_from(&(r + Matrix3::identity() * (d * d * self.init_vel_var)));
            for k in 0..3 {
                p[(IV + k, IV + k)] = self.init_vel_var;
            }
            match yaw_meas {
                Some(y) => {
                    x[IPSI] = y;
                    p[(IPSI, IPSI)] = m.var_rel_yaw;
                }
                None => p[(IPSI, IPSI)] = self.init_yaw_var,
            }
            *tr = Track {
                x,
                p,
                last_update_s: t_s,
                n_updates: 1,
                active: true,
                lost_mode: lost,
            };
            self.active_ids.push(id);
            self.lost_ids.retain(|&a| a != id);
            return true;
        }

        // z = x_now − d·v_now + η (relative motion over the delay, constant-velocity model).
        let innov = z - (tr.rel_pos_l() - tr.rel_vel_l() * d);
        let psi_free = psi_decoupled(&tr.p);
        let out = update_pos_delayed(&mut tr.x, &mut tr.p, d, &innov, &r, self.gate, psi_free);
        if !out.applied() {
            return false;
        }
        if let Some(y) = yaw_meas {
            let innov = wrap_pi(y - tr.x[IPSI]);
            // The position update just mirrored P, so it is exactly symmetric here.
            if psi_free {
                update_yaw_decoupled(&mut tr.x, &mut tr.p, innov, m.var_rel_yaw);
            } else {
                kalman::update_component(&mut tr.x, &mut tr.p, IPSI, innov, m.var_rel_yaw, None);
            }
            tr.x[IPSI] = wrap_pi(tr.x[IPSI]);
        }
        tr.last_update_s = t_s;
        tr.n_updates += 1;
        tr.lost_mode &= lost;
        true
    }

    /// The track of neighbour `id`, if active.
    #[inline]
    pub fn get(&self, id: usize) -> Option<&Track> {
        self.slot(id).map(|k| &self.tracks[k]).filter(|t| t.active)
    }

    /// True if neighbour `id` has an active track.
    #[inline]
    pub fn is_tracked(&self, id: usize) -> bool {
        self.get(id).is_some()
    }

    /// Active tracks with their neighbour IDs, ascending.
    pub fn active(&self) -> impl Iterator<Item = (usize, &Track)> {
        self.ids
            .iter()
            .copied()
            .zip(&self.tracks)
            .filter(|(_, t)| t.active)
    }

    /// Number of trackable neighbour IDs (the capacity).
    #[inline]
    pub fn n_ids(&self) -> usize {
        self.tracks.len()
    }

    /// Drops the track of `id` (e.g. on a safety decision); it re-initialises on the next
    /// measurement.
    pub fn drop_track(&mut self, id: usize) {
        if let Some(id) = self.slot(id) {
            let t = &mut self.tracks[id];
            t.active = false;
            t.lost_mode = false;
            self.active_ids.retain(|&a| a != id);
            self.lost_ids.retain(|&a| a != id);
        }
    }

    #[cfg(test)]
    fn set_omega_sign(&mut self, s: f64) {
        self.omega_sign = s;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::world_to_flying;
    use crate::rng::{ChaCha8Rng, Purpose, stream};
    use rand::RngExt;
    use rand_distr::StandardNormal;

    const DT: f64 = 0.025;
    const SIGMA: f64 = 0.03;

    fn ideal(
        target: usize,
        t: f64,
        rel_l: Vector3<f64>,
        rel_yaw: Option<f64>,
        rng: &mut ChaCha8Rng,
    ) -> RelMeasurement {
        let noise = Vector3::from_fn(|_, _| SIGMA * rng.sample::<f64, _>(StandardNormal));
        RelMeasurement {
            target,
            t_capture_s: t,
            rel_pos_l: rel_l + noise,
            cov_pos_l: Matrix3::identity() * SIGMA * SIGMA,
            rel_yaw,
            var_rel_yaw: 0.05f64.powi(2),
        }
    }

    struct Errs {
        pos_rms: f64,
        pos_max: f64,
        vel_rms: f64,
        prior_rms: f64,
    }

    /// Observer hovering at the origin and yawing at 30 °/s; neighbour at constant 0.5 m/s;
    /// ideal sensor σ = 3 cm at 40 Hz, delivered `delay_steps` late, every `every` steps.
    fn run_cv(omega_sign: f64, every: usize, delay_steps: usize, compensate: bool) -> Errs {
        let p = TrackerConfig {
            compensate_delay: compensate,
            ..Default::default()
        };
        let mut tr = NeighbourTracker::new(&p, 3);
        tr.set_omega_sign(omega_sign);
        let mut rng = stream(21, 0, Purpose::RelativeSensor);
        let yaw_rate = 30f64.to_radians();
        let p0 = Vector3::new(2.0, -2.0, 0.3);
        let vj = Vector3::new(0.0, 0.5, 0.0);
        let truth = |t: f64| world_to_flying(yaw_rate * t, &(p0 + vj * t));
        let truth_v = |t: f64| world_to_flying(yaw_rate * t, &vj);
        let mut pending: [Option<RelMeasurement>; 16] = [None; 16];
        let (mut se, mut sv, mut sp, mut emax, mut n) = (0.0, 0.0, 0.0, 0.0f64, 0);
        for k in 0..400 {
            let t = k as f64 * DT;
            if k > 0 {
                tr.predict(DT, &Vector3::zeros(), yaw_rate, t);
            }
            let prior = tr.get(1).map(|x| x.rel_pos_l());
            if k % every == 0 {
                pending[(k + delay_steps) % 16] = Some(ideal(1, t, truth(t), None, &mut rng));
            }
            if let Some(m) = pending[k % 16].take() {
                tr.update(&m, t);
            }
            if t > 3.0 {
                let track = tr.get(1).expect("track lost");
                let e = (track.rel_pos_l() - truth(t)).norm();
                se += e * e;
                emax = emax.max(e);
                sv += (track.rel_vel_l() - truth_v(t)).norm_squared();
                sp += (prior.unwrap() - truth(t)).norm_squared();
                n += 1;
            }
        }
        let n = n as f64;
        Errs {
            pos_rms: (se / n).sqrt(),
            pos_max: emax,
            vel_rms: (sv / n).sqrt(),
            prior_rms: (sp / n).sqrt(),
        }
    }

    /// Sparse storage: a tracker keyed by a UAV's designed neighbours holds only their tracks,
    /// uses only their measurements, and lists them ascending whatever order they were given.
    #[test]
    fn sparse_tracks_only_the_listed_neighbours() {
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let mut tr = NeighbourTracker::for_ids(&TrackerConfig::default(), &[907, 5, 2]);
        assert_eq!(tr.n_ids(), 3);
        let x = Vector3::new(1.7, 0.0, 0.0);
        assert!(!tr.update(&ideal(3, 0.0, x, None, &mut rng), 0.0));
        assert!(!tr.is_tracked(3));
        assert!(tr.update(&ideal(907, 0.0, x, None, &mut rng), 0.0));
        assert!(tr.update(&ideal(2, 0.0, -x, None, &mut rng), 0.0));
        let ids: Vec<usize> = tr.active().map(|(id, _)| id).collect();
        assert_eq!(ids, vec![2, 907]);
        assert!((tr.get(907).unwrap().rel_pos_l() - x).norm() < 0.2);
        tr.drop_track(907);
        assert!(!tr.is_tracked(907) && tr.is_tracked(2));
    }

    /// The written-out frame turn of `measurement_now` gives the dense products' bits.
    #[test]
    fn structured_frame_turn_matches_dense_bitwise() {
        for k in 0..50 {
            let (s, c) = (-(k as f64 * 0.37 - 9.0)).sin_cos();
            let rot = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
            let l = Matrix3::from_fn(|i, j| ((i * 3 + j + k) as f64 * 0.71).sin());
            let r = l * l.transpose() + Matrix3::identity() * 1e-3;
            let v = Vector3::from_fn(|i, _| ((i + 3 * k) as f64 * 1.3).cos());
            assert_eq!(rot_z_vec(c, s, &v), rot * v);
            assert_eq!(rot_z_cov(c, s, &r), rot * r * rot.transpose());
        }
    }

    #[test]
    fn structured_update_matches_generic() {
        let l = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j) as f64 * 0.61).cos());
        let p0 = l * l.transpose() + SMatrix::<f64, 7, 7>::identity();
        let x0 = SVector::<f64, 7>::from_fn(|i, _| i as f64 * 0.1);
        let r = Matrix3::new(0.02, 0.005, 0.0, 0.005, 0.03, 0.001, 0.0, 0.001, 0.01);
        let nu = Vector3::new(0.1, -0.2, 0.05);
        let d = 0.15;
        let mut h = SMatrix::<f64, 3, 7>::zeros();
        for k in 0..3 {
            h[(k, IX + k)] = 1.0;
            h[(k, IV + k)] = -d;
        }
        let (mut xa, mut pa) = (x0, p0);
        let (mut xb, mut pb) = (x0, p0);
        let oa = kalman::update_innov(&mut xa, &mut pa, &h, &nu, &r, None);
        let ob = update_pos_delayed(&mut xb, &mut pb, d, &nu, &r, None, false);
        assert!((xa - xb).norm() < 1e-12 && (pa - pb).abs().max() < 1e-12);
        match (oa, ob) {
            (
                kalman::UpdateOutcome::Applied { nis: a },
                kalman::UpdateOutcome::Applied { nis: b },
            ) => {
                assert!((a - b).abs() < 1e-12)
            }
            _ => panic!("not applied"),
        }
    }

    /// The reduced updates for an uncorrelated ψ_ij give the full updates' bits.
    #[test]
    fn decoupled_psi_updates_match_full_updates_bitwise() {
        let l = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j) as f64 * 0.43).sin());
        let mut p0 = l * l.transpose() + SMatrix::<f64, 7, 7>::identity();
        for a in 0..IPSI {
            p0[(a, IPSI)] = 0.0;
            p0[(IPSI, a)] = 0.0;
        }
        kalman::symmetrize(&mut p0);
        assert!(psi_decoupled(&p0));
        let x0 = SVector::<f64, 7>::from_fn(|i, _| 0.3 - i as f64 * 0.1);
        let r = Matrix3::new(0.02, 0.005, 0.0, 0.005, 0.03, 0.001, 0.0, 0.001, 0.01);
        let nu = Vector3::new(0.1, -0.2, 0.05);
        let (mut xa, mut pa) = (x0, p0);
        let (mut xb, mut pb) = (x0, p0);
        update_pos_delayed(&mut xa, &mut pa, 0.12, &nu, &r, None, false);
        update_pos_delayed(&mut xb, &mut pb, 0.12, &nu, &r, None, true);
        assert_eq!((xa, pa), (xb, pb));
        kalman::update_component(&mut xa, &mut pa, IPSI, 0.07, 0.003, None);
        update_yaw_decoupled(&mut xb, &mut pb, 0.07, 0.003);
        assert_eq!((xa, pa), (xb, pb));
        assert!(psi_decoupled(&pb));
    }

    #[test]
    fn structured_covariance_prediction_matches_dense() {
        let (dt, dpsi): (f64, f64) = (0.025, 0.3);
        let (s, c) = (-dpsi).sin_cos();
        let l = SMatrix::<f64, 7, 7>::from_fn(|i, j| ((i * 7 + j) as f64 * 0.37).sin());
        let p0 = l * l.transpose() + SMatrix::<f64, 7, 7>::identity();
        let qn = CvNoise {
            xx: 0.1,
            xv: 0.2,
            vv: 0.7,
            psi: 0.05,
        };
        let mut rot = SMatrix::<f64, 7, 7>::identity();
        let mut a = SMatrix::<f64, 7, 7>::identity();
        let mut q = SMatrix::<f64, 7, 7>::zeros();
        for base in [IX, IV] {
            rot[(base, base)] = c;
            rot[(base, base + 1)] = -s;
            rot[(base + 1, base)] = s;
            rot[(base + 1, base + 1)] = c;
        }
        for k in 0..3 {
            a[(IX + k, IV + k)] = dt;
            q[(IX + k, IX + k)] = qn.xx;
            q[(IX + k, IV + k)] = qn.xv;
            q[(IV + k, IX + k)] = qn.xv;
            q[(IV + k, IV + k)] = qn.vv;
        }
        q[(IPSI, IPSI)] = qn.psi;
        let f = rot * a;
        let dense = f * p0 * f.transpose() + q;
        let mut p = p0;
        predict_cov_cv_rot(&mut p, dt, c, s, &qn);
        assert!(
            (p - dense).abs().max() < 1e-12,
            "{}",
            (p - dense).abs().max()
        );
    }

    #[test]
    fn tracks_moving_neighbour_while_yawing_and_sign_matters() {
        let good = run_cv(1.0, 1, 0, true);
        let bad = run_cv(-1.0, 1, 0, true);
        println!(
            "tracker yaw 30°/s: pos RMS {:.4} max {:.4} vel RMS {:.4} prior RMS {:.4}; \
             flipped Ω: pos RMS {:.4} max {:.4} vel RMS {:.4} prior RMS {:.4}",
            good.pos_rms,
            good.pos_max,
            good.vel_rms,
            good.prior_rms,
            bad.pos_rms,
            bad.pos_max,
            bad.vel_rms,
            bad.prior_rms
        );
        assert!(good.pos_rms < 0.10 && good.pos_max < 0.25);
        assert!(good.vel_rms < 0.2, "vel RMS {}", good.vel_rms);
        assert!(bad.vel_rms > 4.0 * good.vel_rms, "flipped Ω not caught");
        assert!(bad.vel_rms > 1.0, "flipped Ω not caught");
    }

    #[test]
    fn timeout_drops_and_redetection_reinitialises() {
        let p = TrackerConfig::default();
        let mut tr = NeighbourTracker::new(&p, 4);
        let mut rng = stream(22, 0, Purpose::RelativeSensor);
        let rel = Vector3::new(1.5, 0.5, 0.0);
        assert!(!tr.is_tracked(2) && tr.get(2).is_none());
        for k in 0..40 {
            let t = k as f64 * DT;
            if k > 0 {
                tr.predict(DT, &Vector3::zeros(), 0.0, t);
            }
            tr.update(&ideal(2, t, rel, None, &mut rng), t);
        }
        assert!(tr.is_tracked(2) && tr.get(2).unwrap().n_updates == 40);
        let t_last = 39.0 * DT;
        let mut k = 40;
        while (k as f64 * DT) - t_last < p.timeout_s - 1e-6 {
            tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
            assert!(tr.is_tracked(2), "dropped early at {}", k as f64 * DT);
            k += 1;
        }
        // Exactly at the timeout (up to rounding) it may go either way; one step later it is gone.
        tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
        k += 1;
        tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
        assert!(!tr.is_tracked(2) && tr.get(2).is_none());
        assert!(!tr.is_tracked(5) && !tr.update(&ideal(5, 0.0, rel, None, &mut rng), 0.0));
        // Re-detection at a new place: fresh track at the measurement, velocity reset.
        let t = k as f64 * DT;
        let rel2 = Vector3::new(-1.0, 2.0, 0.2);
        assert!(tr.update(&ideal(2, t, rel2, None, &mut rng), t));
        let track = tr.get(2).unwrap();
        assert_eq!(track.n_updates, 1);
        assert!((track.rel_pos_l() - rel2).norm() < 0.15);
        assert_eq!(track.rel_vel_l(), Vector3::zeros());
        assert!(track.p[(3, 3)] == p.init_vel_std_mps.powi(2));
    }

    #[test]
    fn rel_yaw_follows_minus_own_yaw_rate() {
        let p = TrackerConfig::default();
        let mut tr = NeighbourTracker::new(&p, 2);
        let mut rng = stream(23, 0, Purpose::RelativeSensor);
        let yaw_rate = 30f64.to_radians();
        let (pj, psi_j) = (Vector3::new(1.2, 0.8, 0.0), 2.5);
        let psi_i = |t: f64| yaw_rate * t;
        let meas = |t: f64, rng: &mut ChaCha8Rng| {
            let rel = world_to_flying(psi_i(t), &pj);
            ideal(0, t, rel, Some(wrap_pi(psi_j - psi_i(t))), rng)
        };
        // One measurement initialises the track with v_ij = 0 (a hovering observer and a
        // static neighbour: the world relative velocity is zero), then 0.45 s of prediction
        // only: ψ_ij and the bearing β_ij must both fall at exactly −ψ̇_i, the range unchanged.
        tr.update(&meas(0.0, &mut rng), 0.0);
        let (yaw0, pos0) = (tr.get(0).unwrap().rel_yaw(), tr.get(0).unwrap().rel_pos_l());
        let mut k = 1;
        for _ in 0..18 {
            tr.predict(DT, &Vector3::zeros(), yaw_rate, k as f64 * DT);
            k += 1;
        }
        let t = (k - 1) as f64 * DT;
        let track = tr.get(0).unwrap();
        assert!(wrap_pi(track.rel_yaw() - (yaw0 - yaw_rate * t)).abs() < 1e-9);
        let beta = |v: &Vector3<f64>| v.y.atan2(v.x);
        let dbeta = wrap_pi(beta(&track.rel_pos_l()) - beta(&pos0));
        assert!((dbeta + yaw_rate * t).abs() < 1e-9, "dβ {dbeta}");
        assert!((track.rel_pos_l().norm() - pos0.norm()).abs() < 1e-9);
        let truth = world_to_flying(psi_i(t), &pj);
        assert!((track.rel_pos_l() - truth).norm() < 0.12);
        // Then 20 s with updates: ψ_ij wraps through ±π several times and stays locked.
        let mut emax = 0.0f64;
        for _ in 0..800 {
            let t = k as f64 * DT;
            tr.predict(DT, &Vector3::zeros(), yaw_rate, t);
            tr.update(&meas(t, &mut rng), t);
            emax = emax.max(wrap_pi(tr.get(0).unwrap().rel_yaw() - (psi_j - psi_i(t))).abs());
            k += 1;
        }
        assert!(emax < 0.1, "ψ_ij max error {emax}");
    }

    /// Observer accelerating at a = (1.0, −0.5, 0.3) m/s² (no yaw) with a static neighbour:
    /// measured for 2 s, then coasted for 0.45 s on the ego-acceleration alone.
    fn ego_accel_coast_error(sign: f64) -> (f64, f64) {
        // The neighbour is static and the ego-motion known: a low process noise is the right
        // tuning here and makes the coasted error a sharp test of the ego-acceleration term.
        let p = TrackerConfig {
            rel_accel_std_mps2: 0.2,
            ..Default::default()
        };
        let mut tr = NeighbourTracker::new(&p, 1);
        let mut rng = stream(24, 0, Purpose::RelativeSensor);
        let a = Vector3::new(1.0, -0.5, 0.3);
        let pj = Vector3::new(3.0, 1.0, 0.0);
        let truth = |t: f64| pj - a * (0.5 * t * t);
        let mut k = 0;
        let mut emax_tracked = 0.0f64;
        loop {
            let t = k as f64 * DT;
            if k > 0 {
                tr.predict(DT, &(a * sign), 0.0, t);
            }
            if t < 2.0 {
                tr.update(&ideal(0, t, truth(t), None, &mut rng), t);
                if t > 1.0 {
                    emax_tracked =
                        emax_tracked.max((tr.get(0).unwrap().rel_pos_l() - truth(t)).norm());
                }
            } else if t > 2.44 {
                let track = tr.get(0).unwrap();
                // Relative velocity of a static neighbour = −v_i = −a t.
                assert!(sign < 0.0 || (track.rel_vel_l() + a * t).norm() < 0.1);
                return (emax_tracked, (track.rel_pos_l() - truth(t)).norm());
            }
            k += 1;
        }
    }

    #[test]
    fn ego_acceleration_is_compensated() {
        let (tracked, coast) = ego_accel_coast_error(1.0);
        let (_, coast_flipped) = ego_accel_coast_error(-1.0);
        println!(
            "ego accel: max err tracked {tracked:.4} m, after 0.45 s coast {coast:.4} m \
             (sign flipped: {coast_flipped:.4} m)"
        );
        assert!(tracked < 0.08 && coast < 0.1, "{tracked} {coast}");
        assert!(coast_flipped > 0.3);
    }

    #[test]
    fn delayed_measurements_are_compensated() {
        // Camera-like: 20 Hz, delivered 150 ms (6 steps) late.
        let comp = run_cv(1.0, 2, 6, true);
        let raw = run_cv(1.0, 2, 6, false);
        println!(
            "delay 150 ms: compensated pos RMS {:.4} max {:.4} vel RMS {:.4}; \
             as-if-current pos RMS {:.4} max {:.4} vel RMS {:.4}",
            comp.pos_rms, comp.pos_max, comp.vel_rms, raw.pos_rms, raw.pos_max, raw.vel_rms
        );
        assert!(comp.pos_rms < 0.07, "compensated RMS {}", comp.pos_rms);
        assert!(raw.pos_rms > 2.0 * comp.pos_rms);
    }

    /// Lost mode (§5.1.1.2, L4605): a neighbour that left the detection area is dropped after
    /// the timeout but remembered; an ID-less measurement near where it was (turned by the own
    /// yaw since) re-acquires it, later ID-less ones keep it, and one with its ID ends the lost
    /// mode. Far, ambiguous, too late or disabled: not used.
    #[test]
    fn lost_mode_reacquires_a_dropped_neighbour_from_id_less_measurements() {
        use crate::sensors::UNIDENTIFIED;
        let p = TrackerConfig::default();
        let mut tr = NeighbourTracker::new(&p, 4);
        let mut rng = stream(23, 0, Purpose::RelativeSensor);
        // The observer yaws at 20 °/s throughout; neighbour 2 holds still in the world.
        let yaw_rate = 20f64.to_radians();
        let p2 = Vector3::new(1.5, 0.5, 0.0);
        let truth = |t: f64| world_to_flying(yaw_rate * t, &p2);
        let mut k = 0;
        let step = |tr: &mut NeighbourTracker, k: &mut usize| {
            *k += 1;
            tr.predict(DT, &Vector3::zeros(), yaw_rate, *k as f64 * DT);
            *k as f64 * DT
        };
        for _ in 0..120 {
            let t = step(&mut tr, &mut k);
            tr.update(&ideal(2, t, truth(t), None, &mut rng), t);
        }
        assert!(tr.is_tracked(2) && !tr.get(2).unwrap().lost_mode);
        // 2 s out of view: dropped for the laws after the 0.5 s timeout, remembered in lost mode.
        let t_last = k as f64 * DT;
        while (k as f64 * DT) < t_last + 2.0 {
            step(&mut tr, &mut k);
        }
        assert!(!tr.is_tracked(2) && tr.tracks[2].lost_mode);
        // The held estimate turned with the own yaw (40° in 2 s: 1.1 m of arc at 1.58 m, more
        // than the 0.5 m gate), so it is where the neighbour now appears.
        let t = k as f64 * DT;
        // Bound: the track coasts 0.5 s on its velocity estimate before the drop (σ_v of a
        // 3 cm / 40 Hz track ≈ 0.1 m/s → ≈ 5 cm); 0.15 m keeps a re-detection well inside the gate.
        let e_held = (tr.tracks[2].rel_pos_l() - truth(t)).norm();
        eprintln!("lost mode: held estimate off by {e_held:.3} m after 2 s");
        assert!(e_held < 0.15, "held estimate off by {e_held:.3} m");
        // An ID-less measurement 1 m away is nobody's; one at the neighbour re-acquires it.
        let far = ideal(
            UNIDENTIFIED,
            t,
            truth(t) + Vector3::new(0.0, 0.0, 1.0),
            None,
            &mut rng,
        );
        assert!(!tr.update(&far, t) && !tr.is_tracked(2));
        assert!(tr.update(&ideal(UNIDENTIFIED, t, truth(t), None, &mut rng), t));
        assert!(tr.is_tracked(2) && tr.get(2).unwrap().lost_mode);
        // While the ID decodes (3 s), ID-less measurements keep the track alive and accurate.
        for _ in 0..120 {
            let t = step(&mut tr, &mut k);
            assert!(tr.update(&ideal(UNIDENTIFIED, t, truth(t), None, &mut rng), t));
        }
        let t = k as f64 * DT;
        assert!((tr.get(2).unwrap().rel_pos_l() - truth(t)).norm() < 0.1);
        // The ID arrives: back to normal; ID-less measurements near an identified track are
        // another slot's view of it and are not used.
        assert!(tr.update(&ideal(2, t, truth(t), None, &mut rng), t));
        assert!(!tr.get(2).unwrap().lost_mode);
        let n = tr.get(2).unwrap().n_updates;
        assert!(!tr.update(&ideal(UNIDENTIFIED, t, truth(t), None, &mut rng), t));
        assert_eq!(tr.get(2).unwrap().n_updates, n);

        // Two neighbours lost 0.4 m apart: a measurement within the gate of both is ambiguous.
        let mut tr = NeighbourTracker::new(&p, 4);
        let (a, b) = (Vector3::new(2.0, 0.0, 0.0), Vector3::new(2.0, 0.4, 0.0));
        tr.update(&ideal(1, 0.0, a, None, &mut rng), 0.0);
        tr.update(&ideal(3, 0.0, b, None, &mut rng), 0.0);
        for k in 1..=40 {
            tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
        }
        let t = 40.0 * DT;
        assert!(!tr.is_tracked(1) && !tr.is_tracked(3));
        let mid = RelMeasurement {
            rel_pos_l: 0.5 * (a + b),
            ..ideal(UNIDENTIFIED, t, a, None, &mut rng)
        };
        assert!(!tr.update(&mid, t));
        // Beyond the lost-mode time it is forgotten.
        let mut k = 40;
        while (k as f64 * DT) < p.timeout_s + p.lost_mode_s + 0.1 {
            k += 1;
            tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
        }
        let t = k as f64 * DT;
        assert!(!tr.tracks[1].lost_mode);
        assert!(!tr.update(&ideal(UNIDENTIFIED, t, a, None, &mut rng), t));

        // Disabled (lost_mode_s = 0): ID-less measurements are never used.
        let off = TrackerConfig {
            lost_mode_s: 0.0,
            ..TrackerConfig::default()
        };
        let mut tr = NeighbourTracker::new(&off, 4);
        tr.update(&ideal(1, 0.0, a, None, &mut rng), 0.0);
        for k in 1..=40 {
            tr.predict(DT, &Vector3::zeros(), 0.0, k as f64 * DT);
        }
        assert!(!tr.tracks[1].lost_mode);
        assert!(!tr.update(&ideal(UNIDENTIFIED, 1.0, a, None, &mut rng), 1.0));
    }
}
