//! Quadrotor dynamics, thesis §3.2, Eqs 3.1–3.6 (MODEL §1): vehicle parameters, the true state,
//! held propeller thrust noise (§6.2.1) and the rigid-body step with a ground plane.

mod params;
mod propellers;
mod rigid_body;
mod state;

pub use params::QuadrotorConfig;
pub use propellers::{PropellerNoise, body_wrench, rotor_thrusts};
pub use rigid_body::{StepConsts, step, step_with};
pub use state::QuadState;
