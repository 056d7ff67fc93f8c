//! Shared helpers for the workspace integration tests (`tests/tests/integration/`): the bundled
//! scenarios, a run flown while sampling M1 (MODEL §7), and the statistics of an M1 series that
//! the thesis bounds are stated in.

use std::path::{Path, PathBuf};

use engine::config::ScenarioConfig;
use engine::sim::Simulation;
use experiments::metrics::MetricsAccumulator;
use nalgebra::Vector3;

/// The file of a bundled scenario, `experiments/scenarios/{name}.toml`.
pub fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../experiments/scenarios")
        .join(format!("{name}.toml"))
}

/// A bundled scenario loaded as `formation run` loads it, with `--set key=value` overrides.
pub fn load_scenario(name: &str, sets: &[&str]) -> ScenarioConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    experiments::scenario::load_scenario(&scenario_path(name), &sets)
        .expect("the bundled scenario loads")
        .0
}

/// Flies `cfg` from `seed` to its end; returns the series of (t, instantaneous M1) of every
/// control step once all UAVs are OPERATING, and the simulation at the end.
pub fn fly(cfg: &ScenarioConfig, seed: u64) -> (Vec<(f64, f64)>, Simulation) {
    let mut sim = Simulation::new(cfg, seed).expect("valid");
    let mut m = MetricsAccumulator::new(&sim);
    let mut out = Vec::new();
    while !sim.finished() {
        sim.step().expect("no divergence");
        m.sample(&sim);
        if sim.all_operating() {
            out.push((sim.t_s(), m.instantaneous_m1(&sim)));
        }
    }
    (out, sim)
}

/// (max, mean) of the M1 samples of a [`fly`] series strictly after `t_s`: the "after
/// convergence" figures of the documented bounds.
pub fn max_mean_after(series: &[(f64, f64)], t_s: f64) -> (f64, f64) {
    let tail: Vec<f64> = series.iter().filter(|x| x.0 > t_s).map(|x| x.1).collect();
    let max = tail.iter().cloned().fold(0.0, f64::max);
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    (max, mean)
}

/// The mean of the UAVs' true positions (the formation centre the external system of §5.2.2
/// measures).
pub fn centroid(sim: &Simulation) -> Vector3<f64> {
    sim.states()
        .iter()
        .fold(Vector3::zeros(), |a, s| a + s.pos_w)
        / sim.states().len() as f64
}
