//! Generic fixed-size Kalman filter steps (thesis Appendix A, L11830): linear prediction
//! `x ← F x (+ input)`, `P ← F P Fᵀ + Q`, and the (E)KF update with gain `K = P Hᵀ S⁻¹`,
//! `S = H P Hᵀ + R`. Appendix A's printed gain lost the inverse of `S` in the PDF flattening
//! (MODEL §0); the form here is the standard one. Everything is stack-allocated `SMatrix`.

use nalgebra::{SMatrix, SVector};

/// What an update did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum UpdateOutcome {
    /// The measurement was fused; `nis` is the normalised innovation squared `νᵀ S⁻¹ ν`.
    Applied {
        /// Normalised innovation squared.
        nis: f64,
    },
    /// The innovation failed the χ² gate (`nis > gate`); state and covariance are unchanged.
    Rejected {
        /// Normalised innovation squared.
        nis: f64,
    },
    /// `S` was not invertible (or not finite); state and covariance are unchanged.
    Singular,
}

impl UpdateOutcome {
    /// True when the measurement was fused.
    #[inline]
    pub fn applied(&self) -> bool {
        matches!(self, UpdateOutcome::Applied { .. })
    }
}

/// Linear prediction `x ← F x`, `P ← F P Fᵀ + Q`. Inputs (`B u`) are added by the caller.
#[inline]
pub fn predict<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    f: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    *x = f * *x;
    predict_cov(p, f, q);
}

/// Covariance part of the prediction, `P ← F P Fᵀ + Q`, symmetrised.
#[inline]
pub fn predict_cov<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    f: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    *p = f * *p * f.transpose() + q;
    symmetrize(p);
}

/// Linear update with measurement `z = H x + η`, `η ~ N(0, R)`.
#[inline]
pub fn update<const N: usize, const M: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    z: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    gate: Option<f64>,
) -> UpdateOutcome {
    let innov = z - h * *x;
    update_innov(x, p, h, &innov, r, gate)
}

/// The gain of an update: `K = P Hᵀ S⁻¹`, with `P Hᵀ` and the NIS `νᵀ S⁻¹ ν`; `Err` when `S` is
/// singular or the innovation is gated out.
#[inline]
#[allow(clippy::type_complexity)]
fn gain<const N: usize, const M: usize>(
    p: &SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    innov: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    gate: Option<f64>,
) -> Result<(SMatrix<f64, N, M>, SMatrix<f64, N, M>, f64), UpdateOutcome> {
    let pht: SMatrix<f64, N, M> = *p * h.transpose();
    let s = h * pht + r;
    let Some(s_inv) = s.try_inverse() else {
        return Err(UpdateOutcome::Singular);
    };
    let nis = (innov.transpose() * s_inv * innov)[(0, 0)];
    if !nis.is_finite() {
        return Err(UpdateOutcome::Singular);
    }
    if let Some(g) = gate
        && nis > g
    {
        return Err(UpdateOutcome::Rejected { nis });
    }
    Ok((pht * s_inv, pht, nis))
}

/// (E)KF update from a given innovation `ν = z − h(x̂)` and Jacobian `H = ∂h/∂x`: the caller
/// computes `ν` so that it can wrap angles or use a nonlinear `h`. Covariance in the symmetric
/// form `P ← P − K S Kᵀ` (equal to Joseph's form for the optimal gain), then symmetrised.
#[inline]
pub fn update_innov<const N: usize, const M: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    innov: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    gate: Option<f64>,
) -> UpdateOutcome {
    let (k, pht, nis) = match gain(p, h, innov, r, gate) {
        Ok(g) => g,
        Err(out) => return out,
    };
    *x += k * innov;
    // K S Kᵀ = K (P Hᵀ)ᵀ for the optimal gain.
    *p -= k * pht.transpose();
    symmetrize(p);
    UpdateOutcome::Applied { nis }
}

/// Like [`update_innov`] but with Joseph's form `P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ`, which
/// keeps `P` positive semi-definite even for a sub-optimal gain or poor conditioning.
pub fn update_innov_joseph<const N: usize, const M: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    h: &SMatrix<f64, M, N>,
    innov: &SVector<f64, M>,
    r: &SMatrix<f64, M, M>,
    gate: Option<f64>,
) -> UpdateOutcome {
    let (k, _, nis) = match gain(p, h, innov, r, gate) {
        Ok(g) => g,
        Err(out) => return out,
    };
    *x += k * innov;
    let ikh = SMatrix::<f64, N, N>::identity() - k * h;
    *p = ikh * *p * ikh.transpose() + k * r * k.transpose();
    symmetrize(p);
    UpdateOutcome::Applied { nis }
}

/// Scalar (E)KF update `z = hᵀ x + η`, `η ~ N(0, r)`, from the innovation `ν`; `h` is the
/// measurement row stored as a column. No matrix inverse: `S = hᵀ P h + r` is a number, and the
/// covariance update `P ← P − (P h)(P h)ᵀ / S` is O(N²).
#[inline]
pub fn update_scalar<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    h: &SVector<f64, N>,
    innov: f64,
    r: f64,
    gate: Option<f64>,
) -> UpdateOutcome {
    let ph: SVector<f64, N> = *p * h;
    let s = h.dot(&ph) + r;
    if !(s > 0.0 && s.is_finite()) {
        return UpdateOutcome::Singular;
    }
    let nis = innov * innov / s;
    if let Some(g) = gate
        && nis > g
    {
        return UpdateOutcome::Rejected { nis };
    }
    let k = ph / s;
    *x += k * innov;
    *p -= k * ph.transpose();
    symmetrize(p);
    UpdateOutcome::Applied { nis }
}

/// Scalar update of a single state component `x[i]` (`h = e_i`): the common case of a direct
/// measurement (height, one velocity axis, an angle), at O(N²) with no row products.
#[inline]
pub fn update_component<const N: usize>(
    x: &mut SVector<f64, N>,
    p: &mut SMatrix<f64, N, N>,
    i: usize,
    innov: f64,
    r: f64,
    gate: Option<f64>,
) -> UpdateOutcome {
    let ph: SVector<f64, N> = p.column(i).into_owned();
    let s = ph[i] + r;
    if !(s > 0.0 && s.is_finite()) {
        return UpdateOutcome::Singular;
    }
    let nis = innov * innov / s;
    if let Some(g) = gate
        && nis > g
    {
        return UpdateOutcome::Rejected { nis };
    }
    let k = ph / s;
    *x += k * innov;
    // P ← P − K Phᵀ, then symmetrised: one pass over the pairs instead of forming the N×N
    // outer product and averaging it with its transpose afterwards. Each entry is the same
    // expression as `P − K Phᵀ` followed by [`symmetrize`] (a pair is read before it is written).
    for b in 0..N {
        for a in 0..b {
            let m = 0.5 * ((p[(a, b)] - k[a] * ph[b]) + (p[(b, a)] - k[b] * ph[a]));
            p[(a, b)] = m;
            p[(b, a)] = m;
        }
        p[(b, b)] -= k[b] * ph[b];
    }
    UpdateOutcome::Applied { nis }
}

/// Replaces `P` by `(P + Pᵀ)/2` so rounding never makes it asymmetric.
#[inline]
pub fn symmetrize<const N: usize>(p: &mut SMatrix<f64, N, N>) {
    for i in 0..N {
        for j in (i + 1)..N {
            let m = 0.5 * (p[(i, j)] + p[(j, i)]);
            p[(i, j)] = m;
            p[(j, i)] = m;
        }
    }
}

/// Normalised estimation error squared `eᵀ P⁻¹ e` (None if `P` is not positive definite).
pub fn nees<const N: usize>(err: &SVector<f64, N>, p: &SMatrix<f64, N, N>) -> Option<f64> {
    let chol = p.cholesky()?;
    Some(err.dot(&chol.solve(err)))
}

/// Quantile of the χ² distribution with `dof` degrees of freedom at the standard-normal
/// quantile `z` (Wilson–Hilferty; relative error < 1e-3 for dof ≥ 10). Used for consistency
/// tests (NEES/NIS bounds) and chosen gate values.
pub fn chi2_quantile_wh(dof: f64, z: f64) -> f64 {
    let a = 2.0 / (9.0 * dof);
    dof * (1.0 - a + z * a.sqrt()).powi(3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{Purpose, stream};
    use nalgebra::{Matrix1, Matrix2, Vector1, Vector2};
    use rand::RngExt;
    use rand_distr::StandardNormal;

    fn is_spd<const N: usize>(p: &SMatrix<f64, N, N>) -> bool {
        (p - p.transpose()).abs().max() == 0.0 && p.cholesky().is_some()
    }

    #[test]
    fn constant_velocity_kf_converges_and_stays_spd() {
        // 1-D constant velocity truth v = 0.7 m/s, position measured with σ = 0.1 m at 10 Hz.
        let mut rng = stream(1, 0, Purpose::RelativeSensor);
        let dt: f64 = 0.1;
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = Matrix2::new(dt.powi(3) / 3.0, dt * dt / 2.0, dt * dt / 2.0, dt) * 1e-4;
        let h = nalgebra::Matrix1x2::new(1.0, 0.0);
        let r = Matrix1::new(0.01);
        let mut x = Vector2::new(0.0, 0.0);
        let mut p = Matrix2::new(1.0, 0.0, 0.0, 1.0);
        let (mut pos, vel) = (2.0, 0.7);
        for _ in 0..300 {
            pos += vel * dt;
            predict(&mut x, &mut p, &f, &q);
            let z = pos + 0.1 * rng.sample::<f64, _>(StandardNormal);
            assert!(update(&mut x, &mut p, &h, &Vector1::new(z), &r, None).applied());
            assert!(is_spd(&p));
        }
        assert!((x[0] - pos).abs() < 0.1, "pos err {}", x[0] - pos);
        assert!((x[1] - vel).abs() < 0.05, "vel err {}", x[1] - vel);
        // Steady-state velocity std must have shrunk far below the prior 1 m/s.
        assert!(p[(1, 1)].sqrt() < 0.05);
    }

    #[test]
    fn perfect_measurement_snaps_state() {
        let mut x = SVector::<f64, 3>::new(1.0, -2.0, 0.5);
        let mut p = SMatrix::<f64, 3, 3>::new(1.0, 0.3, 0.1, 0.3, 2.0, 0.2, 0.1, 0.2, 0.5);
        let h = SMatrix::<f64, 2, 3>::new(1.0, 0.0, 0.0, 0.0, 1.0, 1.0);
        let z = Vector2::new(4.0, 3.0);
        let r = Matrix2::identity() * 1e-12;
        let (mut xj, mut pj) = (x, p);
        assert!(update(&mut x, &mut p, &h, &z, &r, None).applied());
        assert!((h * x - z).norm() < 1e-6, "{}", h * x - z);
        assert!(is_spd(&(p + SMatrix::<f64, 3, 3>::identity() * 1e-9)));
        // Observed directions have collapsed variance.
        assert!((h * p * h.transpose()).norm() < 1e-6);
        // Joseph's form agrees with the symmetric form.
        let innov = z - h * xj;
        assert!(update_innov_joseph(&mut xj, &mut pj, &h, &innov, &r, None).applied());
        assert!((xj - x).norm() < 1e-6 && (pj - p).norm() < 1e-6);
    }

    #[test]
    fn scalar_and_component_updates_match_matrix_update() {
        let p0 = SMatrix::<f64, 3, 3>::new(1.0, 0.3, 0.1, 0.3, 2.0, 0.2, 0.1, 0.2, 0.5);
        let x0 = SVector::<f64, 3>::new(1.0, -2.0, 0.5);
        let (mut xa, mut pa) = (x0, p0);
        let (mut xb, mut pb) = (x0, p0);
        let (mut xc, mut pc) = (x0, p0);
        let h = SMatrix::<f64, 1, 3>::new(0.0, 1.0, 0.0);
        update(
            &mut xa,
            &mut pa,
            &h,
            &Vector1::new(0.4),
            &Matrix1::new(0.2),
            None,
        );
        update_scalar(&mut xb, &mut pb, &h.transpose(), 0.4 - x0[1], 0.2, None);
        update_component(&mut xc, &mut pc, 1, 0.4 - x0[1], 0.2, None);
        assert!((xa - xb).norm() < 1e-12 && (pa - pb).norm() < 1e-12);
        assert!((xa - xc).norm() < 1e-12 && (pa - pc).norm() < 1e-12);
        // Gate: a 10σ innovation is rejected and leaves the state alone.
        let out = update_component(&mut xc, &mut pc, 1, 100.0, 0.2, Some(9.0));
        assert!(matches!(out, UpdateOutcome::Rejected { .. }));
        assert!((xa - xc).norm() < 1e-12);
    }

    #[test]
    fn chi2_quantile_is_accurate() {
        // χ²_{0.975}(10) = 20.483, χ²_{0.025}(100) = 74.222.
        assert!((chi2_quantile_wh(10.0, 1.959964) - 20.483).abs() < 0.05);
        assert!((chi2_quantile_wh(100.0, -1.959964) - 74.222).abs() < 0.05);
    }
}
