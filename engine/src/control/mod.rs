//! Formation control (§3.6, §4.2.2; Fig 4.2's "formation controller" block): the desired geometry
//! and graphs ([`formation::FormationSpec`]) and the baseline range–bearing laws (Eqs 4.9–4.13);
//! the FOV / inter-edge aperture control of §5.2.1 ([`aperture`], Eqs 5.20–5.22); and formation
//! steering, §5.2.2 ([`steering`]: virtual structure Eqs 5.25–5.29, the external system
//! Eqs 5.30–5.32 with Algorithm 2, teleoperator, command link, hierarchical leader-follower).

pub mod aperture;
pub mod avoidance;
pub mod config;
pub mod formation;
pub mod steering;
