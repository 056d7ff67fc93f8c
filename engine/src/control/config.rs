//! The `[control]` section: the formation-control gains of Eqs 4.9–4.13 and the switches of the
//! §5.2.1 aperture control and the (beyond-thesis) avoidance term. It lives apart from
//! [`formation`](super::formation) and [`aperture`](super::aperture) so that both can read their
//! gains from it without importing each other through it.

use super::avoidance::AvoidanceConfig;
use crate::issue::{Checks, ConfigIssue};
use serde::{Deserialize, Serialize};

/// Which K⊥ the aperture term 5.21 uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum KPerp {
    /// K⊥ = 0, as the thesis ran it (§5.2.1.1, L7238: "for simplicity ... this work considers
    /// K⊥ = 0").
    #[default]
    Zero,
    /// K⊥ from Proposition 1 (§5.2.1.1, L7153–7166, orientation of the k side restored;
    /// module docs).
    Proof,
}

/// Formation-control gains (Eqs 4.9–4.13; not given by the thesis, chosen) and switches.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ControlConfig {
    /// k_p of Eqs 4.9/4.10 [1/s²].
    /// Domain: a gain in [0, 1e6] (as every gain of the section).
    pub kp: f64,
    /// k_v of Eqs 4.9/4.10 [1/s].
    /// Domain: a gain.
    pub kv: f64,
    /// k_ψ of Eq 4.11 [1/s].
    /// Domain: a gain.
    pub kpsi: f64,
    /// k_p1 of Eq 4.12 (own height) [1/s²].
    /// Domain: a gain.
    pub kp1: f64,
    /// k_v1 of Eqs 4.12/4.13 (own velocity) [1/s].
    /// Domain: a gain.
    pub kv1: f64,
    /// Saturation of the horizontal acceleration command [m/s²].
    /// Domain: (0, 100].
    pub a_max_mps2: f64,
    /// Saturation of the yaw-rate command [deg/s].
    /// Domain: (0, 3600].
    pub yaw_rate_max_dps: f64,
    /// Aperture (FOV) control, Eqs 5.20–5.21.
    pub fov_constraints: bool,
    /// k_α of Eq 5.21 (see `control::aperture::ApertureParams`) [chosen: 2.0].
    /// Domain: a gain.
    pub k_alpha: f64,
    /// K⊥ of Eq 5.21: `zero` (the thesis) or `proof`.
    pub k_perp: KPerp,
    /// Obstacle avoidance from a short-range proximity sensor — beyond the thesis, which flew
    /// without one (§8.1, L11697–11706, proposes it as an application); off by default and in the thesis comparison.
    pub avoidance: AvoidanceConfig,
}

impl ControlConfig {
    /// Semantic checks of the section, keys relative to it (the root places them under
    /// `control`): each key's domain (its doc comment), then `avoidance`'s.
    pub fn issues(&self) -> Vec<ConfigIssue> {
        let mut c = Checks::new();
        for (k, x) in [
            ("kp", self.kp),
            ("kv", self.kv),
            ("kpsi", self.kpsi),
            ("kp1", self.kp1),
            ("kv1", self.kv1),
            ("k_alpha", self.k_alpha),
        ] {
            c.gain(k, x);
        }
        c.positive(
            "a_max_mps2",
            self.a_max_mps2,
            100.0,
            "an acceleration in m/s²",
        );
        c.positive(
            "yaw_rate_max_dps",
            self.yaw_rate_max_dps,
            3600.0,
            "a rate in deg/s",
        );
        c.extend_under("avoidance", self.avoidance.issues());
        c.finish()
    }
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            kp: 1.2,
            kv: 1.6,
            kpsi: 1.0,
            kp1: 2.0,
            kv1: 0.6,
            a_max_mps2: 3.0,
            yaw_rate_max_dps: 60.0,
            fov_constraints: false,
            k_alpha: 2.0,
            k_perp: KPerp::Zero,
            avoidance: Default::default(),
        }
    }
}
