use super::*;

#[test]
fn layout_counts_rows_and_columns() {
    let mut s = Settings {
        horizon: 3,
        ..Settings::default()
    };
    let l = Layout::new(&s);
    // x 16, u 6, speed slacks 3*2, obstacle slacks 3*2, swept slacks 3*2
    assert_eq!(l.cols, 16 + 6 + 6 + 6 + 6);
    // zero 4 + 12, inputs 12, speeds 12, obstacles 6, swept 6, slack rows 18
    assert_eq!(l.rows, 16 + 12 + 12 + 6 + 6 + 18);
    s.swept_clearance = false;
    let l = Layout::new(&s);
    assert_eq!((l.cols, l.rows), (16 + 6 + 6 + 6, 16 + 12 + 12 + 6 + 12));
    s.approach = Approach::B;
    s.state_constraints = false;
    let l = Layout::new(&s);
    assert_eq!(l.cols, 16 + 6 + 1);
    assert_eq!(l.rows, 16 + 12 + 1 + 5);
}

/// Every per-stage row family moves one stage with the plan (the last stage repeated); the rows
/// without a stage (initial state, the terminal slack's bound, the terminal cone) stay, and
/// those are all the rows.
#[test]
fn shifting_the_multipliers_moves_every_stage_family_one_stage() {
    let n = 4;
    let s = Settings {
        horizon: n,
        approach: Approach::B,
        swept_clearance: true,
        obstacles: vec![
            crate::settings::paper_obstacle(),
            arm_model::Circle {
                center: nalgebra::Vector2::new(-1.0, 1.0),
                r: 0.2,
            },
        ],
        ..Settings::default()
    };
    s.validate().unwrap();
    let ocp = Ocp::new(&s);
    let l = ocp.lay;
    let f = ocp.flat_layout().clone();
    let old: Vec<f64> = (0..l.rows).map(|i| i as f64).collect();
    let mut y = old.clone();
    ocp.shift_duals(&mut y);
    let slack_rows = f.row_sl;
    // (first row, rows per stage) of each family, stages 0..n.
    let families = [
        (f.row_dyn[0], 4),
        (f.row_box[0], 4),
        (f.row_fam[SPEED][0], 4),
        (f.row_fam[OBSTACLE][0], l.n_ob),
        (f.row_fam[SWEPT][0], l.n_sw),
        (slack_rows, 2),
        (slack_rows + 2 * n, l.n_ob),
        (slack_rows + 2 * n + n * l.n_ob, l.n_sw),
    ];
    let mut covered = vec![false; l.rows];
    for (start, block) in families {
        assert!(block > 0);
        for k in 0..n {
            let from = (k + 1).min(n - 1);
            for j in 0..block {
                let row = start + k * block + j;
                assert!(!covered[row], "row {row} in two families");
                covered[row] = true;
                assert_eq!(y[row], old[start + from * block + j], "row {row}");
            }
        }
    }
    let fixed: Vec<usize> = (0..l.rows).filter(|&r| !covered[r]).collect();
    let terminal_slack = f.row_sl + (f.col_t.unwrap() - f.n_w);
    let expect: Vec<usize> = (0..4)
        .chain([terminal_slack])
        .chain(f.row_soc.unwrap()..l.rows)
        .collect();
    assert_eq!(fixed, expect);
    for r in fixed {
        assert_eq!(y[r], old[r]);
    }
}

/// The convexified QP of `ExactRiccati` is the same QP: its step, with the multipliers mapped
/// back, satisfies the stationarity of the original (indefinite) model.
#[test]
fn riccati_convexification_keeps_the_qp() {
    use crate::qp::{ClarabelQp, QpSolver, QpStatus};
    let mut s = Settings {
        horizon: 8,
        q: [15.0, 0.0, 15.0, 0.0],
        ..Settings::default()
    };
    s.solver.hessian = crate::settings::Hessian::ExactRiccati;
    let mut ocp = Ocp::new(&s);
    let x0 = State::new(4.3, 0.5, 4.5, -0.3);
    let xt = State::new(4.712, 0.0, 4.712, 0.0);
    ocp.set_problem(x0, xt);
    // A rollout with a defect at every node, so the shift of q matters.
    let mut traj = Trajectory::zeros(8);
    traj.xs[0] = x0;
    for k in 0..8 {
        traj.us[k] = Input::new(0.5 - 0.1 * k as f64, 0.2);
        traj.xs[k + 1] = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt)
            + State::new(0.01, -0.02, 0.01, 0.03);
    }
    assert!(ocp.linearize(&traj));
    ocp.fill_qp(&traj, None);
    let mut qp = ClarabelQp::new(ocp.qp()).unwrap();
    assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
    let y0 = qp.dual().to_vec();
    ocp.fill_qp(&traj, Some(&y0));
    assert!(
        ocp.curvature.convexified(),
        "the reduced Hessian is positive definite here"
    );
    let curved = ocp
        .blocks
        .iter()
        .any(|b| b[(0, 1)] != 0.0 || b[(0, 2)] != 0.0);
    assert!(curved, "the dynamics' curvature is in the model");
    assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
    let d = qp.primal().to_vec();
    let mut y = qp.dual().to_vec();
    ocp.original_duals(&d, &mut y);
    // |grad + H d + A' y|_inf on the trajectory columns, H the original blocks.
    let l = ocp.lay;
    let stationarity = |y: &[f64]| {
        let mut r = ocp.grad.clone();
        for k in 0..=l.horizon {
            let (cols, m) = l.block_cols(k);
            for a in 0..m {
                for b in 0..m {
                    r[cols[a]] += ocp.blocks[k][(a, b)] * d[cols[b]];
                }
            }
        }
        ocp.qp().a.add_transpose_times(y, &mut r);
        r[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()))
    };
    let worst = stationarity(&y);
    let scale = y.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    assert!(worst < 1e-6 * scale, "stationarity {worst} (scale {scale})");
    // Without the mapping the multipliers of the dynamics rows would be off.
    let off = stationarity(qp.dual());
    assert!(off > 1e3 * worst, "{off} vs {worst}");
}

/// The active rows' proximal term (`augment_active`) on the QP of the next iterate, whose
/// saturated inputs sit 1e-4 inside their bounds: each row's `a` is its row of A on the
/// stage's columns, the augmented QP keeps the step, and `original_duals` gives back its
/// multipliers (which the term moved by gamma 1e-4 = 1 on the saturated inputs' rows).
#[test]
fn active_rows_term_keeps_the_step_and_gives_back_the_multipliers() {
    use crate::qp::{ClarabelQp, QpSolver, QpStatus};
    let s = Settings {
        horizon: 10,
        q: [15.0, 0.0, 15.0, 0.0],
        u_max: [3.0, 1.0],
        ..Settings::default()
    };
    let mut ocp = Ocp::new(&s);
    // Straight up, at rest, with weak motors: the first inputs saturate.
    let x0 = State::new(
        std::f64::consts::FRAC_PI_2,
        0.0,
        std::f64::consts::FRAC_PI_2,
        0.0,
    );
    let xt = State::new(4.712, 0.0, 4.712, 0.0);
    ocp.set_problem(x0, xt);
    let mut traj = Trajectory::zeros(10);
    traj.xs.fill(x0);
    traj.us.fill(Input::new(0.5, -0.3));
    let solve = |ocp: &mut Ocp, traj: &Trajectory| {
        assert!(ocp.linearize(traj));
        ocp.fill_qp(traj, None);
        let mut qp = ClarabelQp::new(ocp.qp()).unwrap();
        assert_eq!(qp.solve(ocp.qp()).status, QpStatus::Solved);
        (qp.primal().to_vec(), qp.dual().to_vec())
    };
    let (d, y) = solve(&mut ocp, &traj);
    let l = ocp.lay;
    // The next iterate, with the saturated inputs 1e-4 inside their bounds.
    for k in 0..l.horizon {
        for j in 0..2 {
            let u = traj.us[k][j] + d[l.cu(k, j)];
            traj.us[k][j] = u.clamp(-s.u_max[j] + 1e-4, s.u_max[j] - 1e-4);
        }
    }
    for k in 0..=l.horizon {
        for i in 0..4 {
            traj.xs[k][i] += d[l.cx(k, i)];
        }
    }
    let (d1, y1) = solve(&mut ocp, &traj);
    assert!(ocp.augment_active(&y), "some rows are active");
    let rows = ocp.aug_rows[..ocp.n_aug].to_vec();
    let saturated = rows
        .iter()
        .filter(|r| r.0 < ocp.flat_layout().row_fam[SPEED][0])
        .count();
    assert!(saturated > 0);
    // Each row's a is its row of A on the stage's columns.
    for &(row, k, _, a) in &rows {
        let (cols, m) = l.block_cols(k);
        for i in 0..m {
            let c = cols[i];
            let mut v = 0.0;
            for p in ocp.qp().a.colptr[c]..ocp.qp().a.colptr[c + 1] {
                if ocp.qp().a.rowval[p] == row {
                    v = ocp.qp().a.nzval[p];
                }
            }
            assert_eq!(v, a[i], "row {row} column {c}");
        }
    }
    // The augmented QP: P + aug on the stage blocks.
    let mut aug_stages = ocp.sqp.clone();
    for (k, st) in aug_stages.stages.iter_mut().enumerate() {
        let m = if k < l.horizon { 6 } else { 4 };
        st.hess += ocp.aug[k].view((0, 0), (m, m));
    }
    let mut aug_flat = ocp.flat.clone();
    aug_flat.fill(&aug_stages);
    let aug_qp = aug_flat.qp().clone();
    let mut qp = ClarabelQp::new(&aug_qp).unwrap();
    assert_eq!(qp.solve(&aug_qp).status, QpStatus::Solved);
    let d2 = qp.primal().to_vec();
    let mut y2 = qp.dual().to_vec();
    let step = d1[..l.n_w()].iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let moved = d1[..l.n_w()]
        .iter()
        .zip(&d2)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        moved <= 1e-5 * step.max(1.0),
        "step moved by {moved} (step {step})"
    );
    // Its multipliers of the active rows are off by -gamma b; original_duals puts that back.
    ocp.curvature = Curvature::ActiveRows;
    ocp.ric.fill(Matrix4::zeros());
    let off = rows
        .iter()
        .fold(0.0f64, |m, r| m.max((y2[r.0] - y1[r.0]).abs()));
    assert!(off > 0.5, "the term moved the multipliers by {off} only");
    ocp.original_duals(&d2, &mut y2);
    let ymax = y1.iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let err = y1
        .iter()
        .zip(&y2)
        .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
    assert!(
        err <= 1e-5 * ymax,
        "multipliers differ by {err} (max {ymax}, before {off})"
    );
    let err_rows = rows
        .iter()
        .fold(0.0f64, |m, r| m.max((y2[r.0] - y1[r.0]).abs()));
    assert!(
        err_rows <= 1e-3 * off,
        "active rows' multipliers differ by {err_rows} ({off} before)"
    );
}

/// Small defects are closed by the rollout, which moves the states by little; larger ones
/// are left to the next QP.
#[test]
fn close_defects_rolls_out_small_defects_only() {
    let s = Settings::default();
    let mut ocp = Ocp::new(&s);
    let x0 = State::new(1.6, 0.3, 1.7, -0.2);
    ocp.set_problem(x0, State::new(4.712, 0.0, 4.712, 0.0));
    let mut exact = Trajectory::zeros(s.horizon);
    exact.xs[0] = x0;
    for k in 0..s.horizon {
        exact.us[k] = Input::new(1.0 - 0.1 * k as f64, -0.5);
        exact.xs[k + 1] = model::step(&s.arm, s.integrator, &exact.xs[k], &exact.us[k], s.dt);
    }
    let parts = |ocp: &mut Ocp, t: &Trajectory| ocp.merit_parts(t).eq_l1;
    for (size, closes) in [(1e-7, true), (1e-4, false)] {
        let mut t = exact.clone();
        for (k, x) in t.xs.iter_mut().enumerate() {
            x[k % 4] += size;
        }
        assert!(parts(&mut ocp, &t) > 0.0);
        assert_eq!(ocp.close_defects(&mut t, 1e-6), closes, "defects of {size}");
        if closes {
            assert!(parts(&mut ocp, &t) < 1e-14);
            let moved = t.xs.iter().zip(&exact.xs).map(|(a, b)| (a - b).abs().max());
            assert!(
                moved.fold(0.0f64, f64::max) < 1e-12,
                "back on the exact rollout"
            );
        } else {
            assert!(parts(&mut ocp, &t) > 1e-4);
        }
    }
}

/// Two plans that differ in their last stage only differ in the merit's cost and penalty by
/// the difference of their tail scores.
#[test]
fn tail_score_differences_are_merit_differences() {
    let s = Settings {
        approach: Approach::B,
        epsilon: 0.01,
        ..Settings::default()
    };
    let mut ocp = Ocp::new(&s);
    let x0 = State::new(1.6, 0.3, 1.7, -0.2);
    ocp.set_problem(x0, State::new(4.712, 0.0, 4.712, 0.0));
    let n = s.horizon;
    let mut a = Trajectory::zeros(n);
    a.xs[0] = x0;
    for k in 0..n {
        a.us[k] = Input::new(8.0 - 0.5 * k as f64, -6.0);
        a.xs[k + 1] = model::step(&s.arm, s.integrator, &a.xs[k], &a.us[k], s.dt);
    }
    let mut b = a.clone();
    b.us[n - 1] = Input::new(-9.0, 9.0);
    b.xs[n] = model::step(&s.arm, s.integrator, &b.xs[n - 1], &b.us[n - 1], s.dt);
    let (ma, mb) = (ocp.merit_parts(&a), ocp.merit_parts(&b));
    let full = (mb.cost + mb.penalty) - (ma.cost + ma.penalty);
    let tail = ocp.tail_score(&b) - ocp.tail_score(&a);
    assert!(full.abs() > 1.0, "the tails differ: {full}");
    assert!(
        (full - tail).abs() <= 1e-9 * full.abs().max(1.0),
        "{full} vs {tail}"
    );
}

/// The swept rows' cache gives the rows a fresh computation gives, and forgets them when the
/// settings (the margin) change.
#[test]
fn swept_cache_matches_a_fresh_computation() {
    let s = Settings::default();
    assert!(s.swept_clearance);
    let x0 = State::new(1.6, 0.3, 1.7, -4.0);
    let mut traj = Trajectory::zeros(s.horizon);
    traj.xs[0] = x0;
    for k in 0..s.horizon {
        traj.us[k] = Input::new(8.0 - 0.5 * k as f64, -6.0);
        traj.xs[k + 1] = model::step(&s.arm, s.integrator, &traj.xs[k], &traj.us[k], s.dt);
    }
    let xt = State::new(4.712, 0.0, 4.712, 0.0);
    let mut warm = Ocp::new(&s);
    warm.set_problem(x0, xt);
    warm.merit_parts(&traj);
    assert!(
        warm.sw_key.iter().all(|k| k.is_some()),
        "the merit filled the cache"
    );
    assert!(warm.linearize(&traj));
    let mut fresh = Ocp::new(&s);
    fresh.set_problem(x0, xt);
    assert!(fresh.linearize(&traj));
    assert_eq!(warm.sw, fresh.sw);
    let mut wider = s.clone();
    wider.clearance_margin = 0.05;
    warm.set_settings(&wider);
    assert!(warm.linearize(&traj));
    let mut fresh_wider = Ocp::new(&wider);
    fresh_wider.set_problem(x0, xt);
    assert!(fresh_wider.linearize(&traj));
    assert_eq!(warm.sw, fresh_wider.sw);
    assert_ne!(warm.sw, fresh.sw, "the margin moved the rows");
}

#[test]
fn pattern_keeps_every_jacobian_entry() {
    let s = Settings {
        horizon: 2,
        approach: Approach::B,
        ..Settings::default()
    };
    let ocp = Ocp::new(&s);
    // x0 4 + dynamics 2*4*(1+4+2) + inputs 8 + speeds 2*2*4 + obstacles 2*2*3
    // + swept 2*2*(4+2+1) + slacks 13 + soc 5
    assert_eq!(ocp.qp().a.nnz(), 4 + 56 + 8 + 16 + 12 + 28 + 13 + 5);
    assert!(ocp.qp().check_dimensions().is_ok());
}

/// The terminal cone's curvature (`add_cone_curvature`) is `fraction mu / |e_N|` along every
/// direction tangent to the cone's sphere and zero along `e_N`, on top of what `aug[N]` held;
/// without a cone multiplier or without a cone there is none.
#[test]
fn cone_curvature_is_tangential_and_scaled_by_the_multiplier() {
    let n = 5;
    let s = Settings {
        horizon: n,
        approach: Approach::B,
        epsilon: 0.01,
        ..Settings::default()
    };
    let mut ocp = Ocp::new(&s);
    let xt = State::new(4.712, 0.0, 4.712, 0.0);
    ocp.set_problem(State::new(1.5, 0.0, 1.5, 0.0), xt);
    let mut traj = Trajectory::zeros(n);
    let e = State::new(0.3, -0.4, 0.0, 1.2);
    traj.xs[n] = xt + e;
    let soc = ocp.flat_layout().row_soc.expect("approach B has the cone");
    let mut y = vec![0.0; ocp.lay.rows];
    assert!(!ocp.add_cone_curvature(&traj, &y, 1.0), "no multiplier");
    let (mu, fraction) = (260.0, 0.5);
    y[soc] = mu;
    let before = Matrix6::<f64>::identity() * 3.0;
    ocp.aug[n] = before;
    assert!(ocp.add_cone_curvature(&traj, &y, fraction));
    let c: Matrix4<f64> = (ocp.aug[n] - before).fixed_view::<4, 4>(0, 0).into_owned();
    let r = e.norm();
    assert!((c * e).norm() < 1e-12 * mu, "radial: {}", c * e);
    let tangent = State::new(0.4, 0.3, 0.0, 0.0);
    assert!(tangent.dot(&e).abs() < 1e-12);
    let expected = fraction * mu / r;
    assert!((c * tangent - tangent * expected).norm() < 1e-9 * expected);
    assert_eq!(
        ocp.aug[n].fixed_view::<2, 2>(4, 4),
        before.fixed_view::<2, 2>(4, 4)
    );
    let mut a = Ocp::new(&Settings {
        horizon: n,
        ..Settings::default()
    });
    let y = vec![mu; a.lay.rows];
    assert!(
        !a.add_cone_curvature(&traj, &y, 1.0),
        "approach A has no cone"
    );
}
