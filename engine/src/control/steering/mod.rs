//! Formation steering, thesis §5.2.2 (L7244–L7887) and §7.2.3–7.2.4 (L10059, L10486).
//!
//! - [`virtual_structure`]: the broadcast formation command (u_vfx, u_vfy, u_zf, u_wfz) and its
//!   local interpretation by every UAV from its *measured* neighbours (Eqs 5.25, 5.28, 5.29).
//! - [`external`]: the system outside the formation that sees only the formation centre: KF
//!   5.30–5.31, heading 5.32, Algorithm 2 (L10197); the leader-follower variant that steers the
//!   leader with `vgoto`; the scripted teleoperator; the command link (loss, delay).
//! - [`leader_follower`]: hop groups L(k), hierarchical weights and upstream leaders (§7.2.4,
//!   MODEL §8).
//!
//! Sign convention for rotation: a positive u_wfz (and a positive yaw rate) turns
//! counter-clockwise seen from above, i.e. right-handed about F_z = W_z = up.

pub mod external;
pub mod leader_follower;
pub mod virtual_structure;

pub use virtual_structure::{CentreEstimate, VsCommand, interpret};
