//! Test-only fault injection (`debug.panic_at_s`, `debug.nan_at_s`): the tests make a run panic
//! or diverge on purpose to check how the runner reports it. Armed only when the scenario asks
//! for it, and applied in a cold function, so a production step pays one untaken branch.

use crate::config::DebugConfig;
use crate::dynamics::QuadState;

/// The faults a scenario asked for.
#[derive(Clone, Debug)]
pub(super) struct FaultInjection {
    panic_at_s: Option<f64>,
    nan_at_s: Option<f64>,
}

impl FaultInjection {
    /// The faults of `debug`, or `None` when it asks for none.
    pub(super) fn arm(debug: &DebugConfig) -> Option<Self> {
        (debug.panic_at_s.is_some() || debug.nan_at_s.is_some()).then_some(Self {
            panic_at_s: debug.panic_at_s,
            nan_at_s: debug.nan_at_s,
        })
    }

    /// At the start of the control period at `t`: panics once `t` ≥ `panic_at_s`; from
    /// `nan_at_s` on, sets UAV 0's true velocity to NaN (the step then reports divergence).
    #[cold]
    #[inline(never)]
    pub(super) fn inject(&self, t: f64, states: &mut [QuadState]) {
        if let Some(tp) = self.panic_at_s
            && t >= tp
        {
            panic!("debug.panic_at_s reached at t = {t:.3} s (test-only fault injection)");
        }
        if let Some(tn) = self.nan_at_s
            && t >= tn
        {
            states[0].vel_w.x = f64::NAN;
        }
    }
}
