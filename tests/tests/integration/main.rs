//! The workspace's behaviour tests, one module per subject, linked as one test binary (one link
//! instead of one per file): `cargo test --release -p formation-tests -- camera::` runs a subject.

mod camera;
mod fuzz;
mod house;
mod ir;
mod robustness;
mod thesis;
