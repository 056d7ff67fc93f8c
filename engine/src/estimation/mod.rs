//! Onboard estimators (thesis Fig 4.2 "Self Pose Estimator" and "Neighbor Relative Pose
//! Estimator"; §4.1–4.2.1, Appendix A): a generic fixed-size Kalman filter, the self-state
//! filter of Eqs 4.2–4.3, and the per-neighbour tracker of Eqs 4.4–4.5.

pub mod kalman;
pub mod neighbour_tracker;
pub mod self_state;

pub use neighbour_tracker::{NeighbourTracker, Track, TrackerConfig};
pub use self_state::{SelfStateConfig, SelfStateEstimator};
