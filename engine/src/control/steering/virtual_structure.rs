//! Virtual-structure steering, thesis §5.2.2–5.2.2.1, Eqs 5.23–5.29 (L7244–L7600).
//!
//! One command `(u_vfx, u_vfy, u_zf, u_wfz)` in the formation frame F is broadcast to every UAV;
//! each interprets it from its *measured* neighbours only (no inter-UAV communication):
//! - 5.28 `Î_Fx = mean_j (cos(β_ij + γ_ij), sin(β_ij + γ_ij))` in L_i, with γ_ij the known angle
//!   from the desired bearing i→j to the formation x axis: in F the bearing i→j has angle
//!   `θ_ij,d = atan2(x_fj − x_fi)`, so `γ_ij = −θ_ij,d` (independent of i's own heading). The mean
//!   is normalised to a unit axis when `steering.normalise_axis` is on (the engine default) [beyond
//!   the thesis: under distortion the raw mean is shorter than 1 and only shrinks the commanded
//!   speed; docs/DEPARTURES.md]; off, Î_Fx is the printed raw mean of unit vectors, as in the
//!   §7.2.4 reproduction scenarios. `Î_Fy = I_z × Î_Fx` either way.
//! - Centre: [`CentreEstimate::Printed`] is 5.29, `x̂_fi = (1/N_i) Σ_j x_ij`; for a complete graph
//!   `Σ_{j≠i} x_ij = N (c − x_i)`, so it overestimates the offset to the centre by N/(N−1) and the
//!   formation turns about the true centre at N/(N−1)·u_wfz (MODEL §8); for an incomplete graph it
//!   is the centroid of the neighbours, not the formation's. [`CentreEstimate::Exact`] adds each
//!   measured neighbour's known offset to the centre, `x̂_fi = mean_j (x_ij + R(Î_Fx)(−x_fj))`,
//!   exact whenever the measurements are.
//! - 5.25 `v_h,d = Î_Fx u_vfx + Î_Fy u_vfy + (rotation)`, `z_d = u_zf − (1/(N−1)) Σ z_ij,d`.
//!
//! **Rotation sign.** 5.24 prints the rotation term as `e_ci r_c⊥i u_wfz` with
//! `r_c⊥i = I_z × r_ci` and r_ci pointing from i *to* the centre: that velocity is
//! `u_wfz I_z × (c − x_i)`, a *clockwise* turn for u_wfz > 0, i.e. a rotation about −z, at odds
//! with a formation angular velocity `w_f = (0, 0, u_wfz)` in F (z up). We take the right-handed
//! convention (positive = counter-clockwise seen from above): the term used is
//! `−e_ci r_c⊥i u_wfz = u_wfz I_z × (x_i − c)`. Algorithm 2's `u_wfz = −k_w·angle` then reduces
//! the heading error when `angle = ψ̂_f − ψ_f,d` (see `external`).
//!
//! Per-step, allocation-free.

use crate::control::aperture::perp;
use crate::control::formation::{FormationSpec, NeighbourEstimate};
use crate::math::rot2;
use nalgebra::Vector2;

/// The broadcast formation motion command (§5.2.2), in the formation frame F.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VsCommand {
    /// Desired formation velocity along F_x [m/s].
    pub u_vfx: f64,
    /// Desired formation velocity along F_y [m/s].
    pub u_vfy: f64,
    /// Desired formation height \[m\].
    pub u_zf: f64,
    /// Desired formation angular velocity about F_z [rad/s], positive counter-clockwise seen
    /// from above.
    pub u_wfz: f64,
}

impl Default for VsCommand {
    /// The default motion command of `formation-config` (§6.1.1, L8063–8065): zero velocity at 1 m.
    fn default() -> Self {
        Self::hold(1.0)
    }
}

impl VsCommand {
    /// Hover in place at formation height `z_m`.
    pub fn hold(z_m: f64) -> Self {
        Self {
            u_vfx: 0.0,
            u_vfy: 0.0,
            u_zf: z_m,
            u_wfz: 0.0,
        }
    }

    /// Horizontal velocity command (u_vfx, u_vfy).
    pub fn u_vfh(&self) -> Vector2<f64> {
        Vector2::new(self.u_vfx, self.u_vfy)
    }
}

/// How a UAV estimates the offset to the formation centre (5.29 as printed, or exact).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CentreEstimate {
    /// 5.29 as printed: the mean of the measured neighbour positions (thesis comparison).
    #[default]
    Printed,
    /// Each measured neighbour plus its known offset to the centre (switchable improvement).
    Exact,
    /// Resolved at load (`sim::resolve_auto`): `printed` up to the thesis's six UAVs, `exact`
    /// beyond, where the printed mean of the neighbours is a local centroid. Unresolved (a
    /// config built in code and flown without resolution) it is the printed law.
    Auto,
}

/// UAV i's local interpretation of a [`VsCommand`] (Eq 5.25), with its estimates.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VsInterpretation {
    /// Desired horizontal velocity v_h,d in L_i [m/s].
    pub v_h_d_l: Vector2<f64>,
    /// Desired height z_d \[m\].
    pub z_d: f64,
    /// Angle of Î_Fx in L_i, i.e. the estimate of ψ_f − ψ_i \[rad\].
    pub fx_angle_l: f64,
    /// Estimated offset to the formation centre x̂_fi = ê_ci r̂_ci in L_i \[m\].
    pub centre_l: Vector2<f64>,
    /// Number of measured neighbours used (0: no estimate, v_h,d = 0).
    pub n_used: usize,
}

/// γ_ij: the known angle from the desired bearing i→j to the formation x axis (Fig 5.24b).
#[inline]
pub fn gamma(spec: &FormationSpec, i: usize, j: usize) -> f64 {
    let d = spec.pos_f[j] - spec.pos_f[i];
    -d.y.atan2(d.x)
}

/// Eq 5.25 with the estimates 5.28/5.29 (or the exact centre), full diagnostics. Only designed
/// neighbours of i with a non-zero horizontal range are used; with none, the UAV holds
/// (`v_h,d = 0`) at `u_zf`. `normalise_axis`: Î_Fx normalised to a unit axis (beyond the
/// thesis), or the printed raw mean of Eq 5.28.
pub fn interpret_full(
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
    cmd: &VsCommand,
    centre: CentreEstimate,
    normalise_axis: bool,
) -> VsInterpretation {
    // 5.28: every measured bearing, rotated by its known γ_ij, votes for the F_x axis.
    let mut fx = Vector2::zeros();
    let mut n = 0usize;
    for nb in nbrs {
        let x = nb.rel_pos_l.xy();
        if !spec.is_neighbour(i, nb.id) || x.norm_squared() < 1e-12 {
            continue;
        }
        let a = x.y.atan2(x.x) + gamma(spec, i, nb.id);
        let (s, c) = a.sin_cos();
        fx += Vector2::new(c, s);
        n += 1;
    }
    // Flat formations (MODEL §9): Σ z_ij,d = 0, so z_d = u_zf.
    let z_d = cmd.u_zf;
    if n == 0 || fx.norm_squared() < 1e-18 {
        return VsInterpretation {
            z_d,
            ..Default::default()
        };
    }
    let fx_angle = fx.y.atan2(fx.x);
    let fx = if normalise_axis {
        fx / fx.norm()
    } else {
        fx / n as f64
    };
    let fy = perp(&fx);
    // 5.29 (printed) or exact: x̂_fi in L_i.
    let mut c = Vector2::zeros();
    for nb in nbrs {
        let x = nb.rel_pos_l.xy();
        if !spec.is_neighbour(i, nb.id) || x.norm_squared() < 1e-12 {
            continue;
        }
        c += match centre {
            CentreEstimate::Printed | CentreEstimate::Auto => x,
            // c − x_i = x_ij + (c − x_j), and c − x_j = −x_fj in F, rotated into L_i by Î_Fx.
            CentreEstimate::Exact => x + rot2(fx_angle, &(-spec.pos_f[nb.id])),
        };
    }
    c /= n as f64;
    // 5.25, rotation term with the right-handed sign (module docs): u_wfz I_z × (x_i − c).
    let v = fx * cmd.u_vfx + fy * cmd.u_vfy - perp(&c) * cmd.u_wfz;
    VsInterpretation {
        v_h_d_l: v,
        z_d,
        fx_angle_l: fx_angle,
        centre_l: c,
        n_used: n,
    }
}

/// Eq 5.25 for UAV `i`: `(v_h,d in L_i, z_d)` from its measured neighbours `nbrs`, with the
/// axis estimate normalised (the engine default).
pub fn interpret(
    spec: &FormationSpec,
    i: usize,
    nbrs: &[NeighbourEstimate],
    cmd: &VsCommand,
    centre: CentreEstimate,
) -> (Vector2<f64>, f64) {
    let r = interpret_full(spec, i, nbrs, cmd, centre, true);
    (r.v_h_d_l, r.z_d)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::formation::{FormationConfig, GraphKind};
    use crate::math::{world_to_flying, wrap_pi};
    use nalgebra::Vector3;

    fn spec(n: usize, graph: GraphKind) -> FormationSpec {
        FormationSpec::from_config(&FormationConfig {
            n_uav: n,
            graph,
            ..Default::default()
        })
    }

    /// Exact measurements of i's designed neighbours from world positions and headings.
    fn measure(
        s: &FormationSpec,
        i: usize,
        x: &[Vector2<f64>],
        psi: &[f64],
    ) -> Vec<NeighbourEstimate> {
        s.neighbours[i]
            .iter()
            .map(|&j| {
                let d = x[j] - x[i];
                NeighbourEstimate {
                    id: j,
                    rel_pos_l: world_to_flying(psi[i], &Vector3::new(d.x, d.y, 0.0)),
                    rel_vel_l: Vector3::zeros(),
                    rel_yaw: wrap_pi(psi[j] - psi[i]),
                    weight: 1.0 / s.neighbours[i].len() as f64,
                }
            })
            .collect()
    }

    /// World placement of the desired shape with formation yaw `psi_f` about `c`, and arbitrary
    /// individual headings (the interpretation must not depend on them).
    fn place(s: &FormationSpec, c: Vector2<f64>, psi_f: f64) -> (Vec<Vector2<f64>>, Vec<f64>) {
        let x = s.pos_f.iter().map(|p| c + rot2(psi_f, p)).collect();
        let psi = (0..s.n()).map(|i| 0.7 * i as f64 - 1.1).collect();
        (x, psi)
    }

    fn world_vel(
        s: &FormationSpec,
        x: &[Vector2<f64>],
        psi: &[f64],
        cmd: &VsCommand,
        ce: CentreEstimate,
    ) -> Vec<Vector2<f64>> {
        (0..s.n())
            .map(|i| {
                let (v, _) = interpret(s, i, &measure(s, i, x, psi), cmd, ce);
                rot2(psi[i], &v)
            })
            .collect()
    }

    #[test]
    fn translation_follows_the_formation_axes_whatever_the_heading() {
        for (n, graph) in [(4, GraphKind::Complete), (6, GraphKind::Ring)] {
            let s = spec(n, graph);
            let psi_f = 0.4;
            let (x, psi) = place(&s, Vector2::new(3.0, -2.0), psi_f);
            for ce in [CentreEstimate::Printed, CentreEstimate::Exact] {
                let cmd = VsCommand {
                    u_vfx: 1.0,
                    u_vfy: -0.5,
                    u_zf: 1.3,
                    u_wfz: 0.0,
                };
                for (i, v) in world_vel(&s, &x, &psi, &cmd, ce).iter().enumerate() {
                    let want = rot2(psi_f, &Vector2::new(1.0, -0.5));
                    assert!((v - want).norm() < 1e-12, "{n} {ce:?} {i}: {v} vs {want}");
                }
                let (_, z) = interpret(&s, 0, &measure(&s, 0, &x, &psi), &cmd, ce);
                assert_eq!(z, 1.3);
                // Estimated axis angle in L_i is ψ_f − ψ_i.
                let r = interpret_full(&s, 1, &measure(&s, 1, &x, &psi), &cmd, ce, true);
                assert!(wrap_pi(r.fx_angle_l - (psi_f - psi[1])).abs() < 1e-12);
            }
        }
    }

    /// Integrates the interpreted velocities (positions only, RK2, headings fixed: the
    /// interpretation does not use them) and returns the formation's mean rotation rate about its
    /// true centre and the final shape error.
    fn rotation_rate(s: &FormationSpec, ce: CentreEstimate, u: f64) -> (f64, f64) {
        let c0 = Vector2::new(1.0, 2.0);
        let (mut x, psi) = place(s, c0, 0.2);
        let cmd = VsCommand {
            u_wfz: u,
            ..VsCommand::hold(1.0)
        };
        let (dt, t_end) = (0.002, 2.0);
        let ang0 = (x[0] - c0).y.atan2((x[0] - c0).x);
        for _ in 0..(t_end / dt) as usize {
            let v1 = world_vel(s, &x, &psi, &cmd, ce);
            let mid: Vec<_> = x.iter().zip(&v1).map(|(p, v)| p + v * (0.5 * dt)).collect();
            let v2 = world_vel(s, &mid, &psi, &cmd, ce);
            for (p, v) in x.iter_mut().zip(&v2) {
                *p += v * dt;
            }
        }
        let c = x.iter().fold(Vector2::zeros(), |a, p| a + p) / s.n() as f64;
        assert!((c - c0).norm() < 1e-6, "turns about the true centre");
        let ang = (x[0] - c).y.atan2((x[0] - c).x);
        let mut shape = 0.0f64;
        for (i, j) in (0..s.n()).flat_map(|i| ((i + 1)..s.n()).map(move |j| (i, j))) {
            shape = shape.max(((x[j] - x[i]).norm() - s.desired_range(i, j)).abs());
        }
        (wrap_pi(ang - ang0) / t_end, shape)
    }

    #[test]
    fn positive_u_wfz_turns_counter_clockwise_printed_faster() {
        let s = spec(4, GraphKind::Complete);
        let u = 0.3;
        let (printed, sh_p) = rotation_rate(&s, CentreEstimate::Printed, u);
        let (exact, sh_e) = rotation_rate(&s, CentreEstimate::Exact, u);
        eprintln!(
            "u_wfz {u}: printed {printed:.6} rad/s (N/(N−1)·u = {:.6}), exact {exact:.6}",
            u * 4.0 / 3.0
        );
        assert!(printed > 0.0 && exact > 0.0, "CCW");
        assert!((printed - u * 4.0 / 3.0).abs() < 1e-4, "{printed}");
        assert!((exact - u).abs() < 1e-4, "{exact}");
        // Rigid rotation: the shape is kept.
        assert!(sh_p < 1e-5 && sh_e < 1e-5);
        // Negative turns clockwise.
        assert!(rotation_rate(&s, CentreEstimate::Exact, -u).0 < 0.0);
    }

    #[test]
    fn exact_centre_on_an_incomplete_graph() {
        // Ring of 6: the printed mean of the two neighbours is not the centre; the exact one is.
        let s = spec(6, GraphKind::Ring);
        let (x, psi) = place(&s, Vector2::new(-1.0, 0.5), -0.9);
        let c = Vector2::new(-1.0, 0.5);
        for i in 0..6 {
            let m = measure(&s, i, &x, &psi);
            let want = world_to_flying(psi[i], &Vector3::new(c.x - x[i].x, c.y - x[i].y, 0.0)).xy();
            let e = interpret_full(
                &s,
                i,
                &m,
                &VsCommand::default(),
                CentreEstimate::Exact,
                true,
            );
            assert!((e.centre_l - want).norm() < 1e-12);
            let p = interpret_full(
                &s,
                i,
                &m,
                &VsCommand::default(),
                CentreEstimate::Printed,
                true,
            );
            assert!((p.centre_l - want).norm() > 0.5);
        }
        assert!((rotation_rate(&s, CentreEstimate::Exact, 0.2).0 - 0.2).abs() < 1e-4);
    }

    #[test]
    fn sign_one_perturbed_neighbour_keeps_the_command_direction() {
        // A neighbour displaced 0.2 m tilts that UAV's axis estimate a little, but a forward
        // command still moves every UAV forward (positive projection on the true F_x) and a
        // positive rotation still turns it counter-clockwise about the centre.
        let s = spec(4, GraphKind::Complete);
        let (mut x, psi) = place(&s, Vector2::zeros(), 0.0);
        x[2] += Vector2::new(0.2, -0.1);
        let fwd = VsCommand {
            u_vfx: 1.0,
            ..VsCommand::hold(1.0)
        };
        for v in world_vel(&s, &x, &psi, &fwd, CentreEstimate::Exact) {
            assert!(v.x > 0.95 && v.y.abs() < 0.1, "{v}");
        }
        let rot = VsCommand {
            u_wfz: 0.3,
            ..VsCommand::hold(1.0)
        };
        let c = x.iter().fold(Vector2::zeros(), |a, p| a + p) / 4.0;
        for ce in [CentreEstimate::Printed, CentreEstimate::Exact] {
            for (i, v) in world_vel(&s, &x, &psi, &rot, ce).iter().enumerate() {
                let tangent = perp(&(x[i] - c));
                assert!(v.dot(&tangent) > 0.0, "{ce:?} {i}");
            }
        }
        // No neighbours: hold.
        let (v, z) = interpret(&s, 0, &[], &fwd, CentreEstimate::Exact);
        assert_eq!((v, z), (Vector2::zeros(), 1.0));
    }
}
