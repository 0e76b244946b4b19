use super::cone::{arrow_solve, jordan, mat_vec, soc_min_eig, soc_step};
use super::*;
use crate::ocp::Ocp;
use crate::qp::stage::{Family, QpStage, Sides, StageRows};
use crate::settings::{Approach, Integrator, Settings};
use arm_model::{Convention, State};

fn close(a: f64, b: f64, tol: f64) {
    assert!((a - b).abs() <= tol, "{a} vs {b}");
}

/// One stage of inputs only (no states, no dynamics): cost `1/2 u' H u + g' u`, input boxes
/// `lbu <= u <= ubu`, and `rows` as one hard family.
fn inputs_only(h: &[f64], g: &[f64], lbu: f64, ubu: f64, rows: StageRows) -> StageQp {
    let nu = g.len();
    let mut st = QpStage::zeros(0, nu, 0, vec![rows]);
    st.hess = DMatrix::from_row_slice(nu, nu, h);
    st.grad = DVector::from_row_slice(g);
    st.lbu.fill(lbu);
    st.ubu.fill(ubu);
    StageQp {
        stages: vec![st],
        x0: DVector::zeros(0),
        families: vec![Family {
            soft: false,
            penalty: 0.0,
        }],
        terminal: None,
    }
}

/// Solve the flat form of `sqp` with a Riccati solver built from it.
fn solved(sqp: &StageQp) -> (RiccatiQp, QpOutcome) {
    let flat = FlatQp::new(sqp);
    let mut s = RiccatiQp::new(sqp).unwrap();
    let out = s.solve(flat.qp());
    (s, out)
}

#[test]
fn inequality_qp_solution_and_multiplier() {
    // min 1/2 (x^2 + y^2) - x - y  s.t.  x + y <= 1: (1/2, 1/2), multiplier 1/2 (flat rows: the
    // four input-box rows, then the row).
    let mut row = StageRows::new(&[Sides::Upper], &[&[0, 1]]);
    row.val.copy_from_slice(&[1.0, 1.0]);
    row.hi[0] = 1.0;
    let sqp = inputs_only(&[1.0, 0.0, 0.0, 1.0], &[-1.0, -1.0], -10.0, 10.0, row);
    let (s, out) = solved(&sqp);
    assert_eq!(out.status, QpStatus::Solved);
    close(s.primal()[0], 0.5, 1e-9);
    close(s.primal()[1], 0.5, 1e-9);
    close(s.dual()[4], 0.5, 1e-9);
}

#[test]
fn box_projection_duals_on_the_active_side() {
    // min 1/2 |u - c|^2, -1 <= u <= 1: u = clamp(c), dual |c| - 1 on the active bound.
    let c = [3.0, -0.25, -2.0];
    let eye = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let g: Vec<f64> = c.iter().map(|v| -v).collect();
    let sqp = inputs_only(&eye, &g, -1.0, 1.0, StageRows::empty());
    let (s, out) = solved(&sqp);
    assert_eq!(out.status, QpStatus::Solved);
    for (z, want) in s.primal().iter().zip([1.0, -0.25, -1.0]) {
        close(*z, want, 1e-9);
    }
    let want_y = [2.0, 0.0, 0.0, 0.0, 0.0, 1.0];
    for (y, want) in s.dual().iter().zip(want_y) {
        close(*y, want, 1e-8);
    }
}

/// A two-stage LQ problem with a known solution: x0 = 1 (fixed), x1 = x0 + u0, cost
/// 1/2 (x0^2 + u0^2 + x1^2), `u0 <= bound` as a hard row, |u0| <= 10 not binding. Flat
/// columns (x0, x1, u0), rows (x0 = 1, dynamics, two box rows, the bound).
fn two_stage(bound: f64) -> StageQp {
    let mut row = StageRows::new(&[Sides::Upper], &[&[1]]);
    row.val[0] = 1.0;
    row.hi[0] = bound;
    let mut s0 = QpStage::zeros(1, 1, 1, vec![row]);
    s0.a[(0, 0)] = 1.0;
    s0.b[(0, 0)] = 1.0;
    s0.hess = DMatrix::identity(2, 2);
    s0.lbu[0] = -10.0;
    s0.ubu[0] = 10.0;
    let mut s1 = QpStage::zeros(1, 0, 0, vec![StageRows::empty()]);
    s1.hess[(0, 0)] = 1.0;
    StageQp {
        stages: vec![s0, s1],
        x0: DVector::from_element(1, 1.0),
        families: vec![Family {
            soft: false,
            penalty: 0.0,
        }],
        terminal: None,
    }
}

#[test]
fn two_stage_lq_with_and_without_an_active_bound() {
    // Unconstrained: min u^2 + (1 + u)^2 -> u = -1/2, x1 = 1/2; the dynamics multiplier is
    // -x1 (stationarity in x1: x1 + y_dyn = 0), the initial one -(x0 - y_dyn) = -(1 + 1/2).
    let mut sqp = two_stage(0.0);
    let mut flat = FlatQp::new(&sqp);
    let mut s = RiccatiQp::new(&sqp).unwrap();
    assert_eq!(s.solve(flat.qp()).status, QpStatus::Solved);
    let z = s.primal().to_vec();
    close(z[0], 1.0, 1e-9);
    close(z[2], -0.5, 1e-9);
    close(z[1], 0.5, 1e-9);
    let y = s.dual().to_vec();
    close(y[1], -0.5, 1e-8);
    close(y[0], -1.5, 1e-8);
    close(y[4], 0.0, 1e-8);
    // u0 <= -0.8: u = -0.8, x1 = 0.2, bound multiplier from u + y_dyn * (-1) + y_b = 0:
    // y_dyn = -0.2, y_b = 0.8 - 0.2 = 0.6.
    sqp.stages[0].rows[0].hi[0] = -0.8;
    flat.fill(&sqp);
    assert_eq!(s.solve(flat.qp()).status, QpStatus::Solved);
    let z = s.primal();
    close(z[2], -0.8, 1e-7);
    close(z[1], 0.2, 1e-7);
    close(s.dual()[4], 0.6, 1e-7);
}

#[test]
fn inconsistent_stage_qps_are_refused_and_the_ocps_accepted() {
    let sqp = two_stage(0.0);
    // A row on a column outside its stage.
    let mut bad = sqp.clone();
    bad.stages[0].rows[0].col[0] = 2;
    let e = RiccatiQp::new(&bad).unwrap_err().to_string();
    assert!(e.contains("stage 0: inconsistent rows"), "{e}");
    // Dynamics that do not map to the next stage.
    let mut bad = sqp.clone();
    bad.stages[0].a = DMatrix::zeros(2, 1);
    let e = RiccatiQp::new(&bad).unwrap_err().to_string();
    assert!(e.contains("stage 0: dynamics"), "{e}");
    // Approach B's OCP (its terminal cone on the last stage) and approach A's.
    for approach in [Approach::B, Approach::A] {
        let s = Settings {
            approach,
            ..Settings::default()
        };
        let mut ocp = Ocp::new(&s);
        let traj = crate::ocp::Trajectory::zeros(ocp.settings().horizon);
        ocp.linearize(&traj);
        ocp.fill_qp(&traj, None);
        if let Err(e) = RiccatiQp::new(ocp.stage_qp()) {
            panic!("approach {approach:?} refused: {e}");
        }
    }
}

#[test]
fn non_finite_data_fails_without_panicking() {
    let sqp = two_stage(0.0);
    let mut qp = FlatQp::new(&sqp).qp().clone();
    let mut s = RiccatiQp::new(&sqp).unwrap();
    qp.q[2] = f64::NAN;
    assert_eq!(s.solve(&qp).status, QpStatus::Failed);
    qp.q[2] = 0.0;
    qp.p.nzval[0] = f64::INFINITY;
    assert_eq!(s.solve(&qp).status, QpStatus::Failed);
    qp.p.nzval[0] = 1.0;
    assert_eq!(s.solve(&qp).status, QpStatus::Solved);
    // A changed unit coefficient (x1's in its dynamics row) is no longer the structure the
    // solver was built for.
    qp.a.nzval[qp.a.colptr[1]] = 2.0;
    assert_eq!(s.solve(&qp).status, QpStatus::Failed);
}

/// The paper's start: both links straight up, at rest.
fn top() -> State {
    use std::f64::consts::FRAC_PI_2;
    State::new(FRAC_PI_2, 0.0, FRAC_PI_2, 0.0)
}

fn paper_a(horizon: usize, integrator: Integrator, convention: Convention) -> Settings {
    let mut s = Settings {
        horizon,
        integrator,
        q: [15.0, 0.0, 15.0, 0.0],
        ..Settings::default()
    };
    s.arm.convention = convention;
    s.solver.time_limit = 1e6;
    s
}

/// `set_accuracy` loosens the tolerances within [defaults, reduced_tol]; on the paper's first
/// QP the looser solve takes no more iterations and lands within its tolerance of the tight one.
#[test]
fn set_accuracy_loosens_within_bounds_and_keeps_the_solution() {
    let s = paper_a(20, Integrator::Euler, Convention::Absolute);
    let mut ocp = Ocp::new(&s);
    let top = top();
    let xt = State::new(
        1.5 * std::f64::consts::PI,
        0.0,
        1.5 * std::f64::consts::PI,
        0.0,
    );
    ocp.set_problem(top, xt);
    let traj = crate::ocp::Trajectory {
        xs: vec![top; 21],
        us: vec![arm_model::Input::new(1.0, -0.5); 20],
    };
    assert!(ocp.linearize(&traj));
    ocp.fill_qp(&traj, None);
    let mut tight = RiccatiQp::new(ocp.stage_qp()).unwrap();
    let mut loose = RiccatiQp::new(ocp.stage_qp()).unwrap();
    loose.set_accuracy(1e-7);
    assert_eq!(loose.options.tol_gap, 1e-7);
    assert_eq!(loose.options.tol_feas, 1e-7);
    let a = tight.solve(ocp.qp());
    let b = loose.solve(ocp.qp());
    assert_eq!(a.status, QpStatus::Solved);
    assert_eq!(b.status, QpStatus::Solved);
    assert!(
        b.iterations <= a.iterations,
        "{} vs {}",
        b.iterations,
        a.iterations
    );
    let size = tight.primal().iter().fold(1.0f64, |m, v| m.max(v.abs()));
    let gap = tight
        .primal()
        .iter()
        .zip(loose.primal())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
    assert!(gap <= 1e-4 * size, "{gap} (size {size})");
    // Clamped: never looser than the reduced accuracy, never tighter than the defaults.
    loose.set_accuracy(1.0);
    assert_eq!(loose.options.tol_gap, loose.options.reduced_tol);
    loose.set_accuracy(1e-15);
    let d = RiccatiOptions::default();
    assert_eq!(
        (
            loose.options.tol_feas,
            loose.options.tol_gap,
            loose.options.tol_comp
        ),
        (d.tol_feas, d.tol_gap, d.tol_comp)
    );
}

/// A warm start from the previous SQP iteration's multipliers reaches the cold start's solution
/// of the next QP; the same QP warm-started from its own multipliers takes at most half the
/// cold start's iterations; a warm start is used once; multipliers that belong to nothing (1e12 everywhere) still end at the solution.
#[test]
fn warm_start_from_the_last_multipliers_saves_iterations_and_keeps_the_solution() {
    let s = paper_a(20, Integrator::Euler, Convention::Absolute);
    let mut ocp = Ocp::new(&s);
    let xt = State::new(
        1.5 * std::f64::consts::PI,
        0.0,
        1.5 * std::f64::consts::PI,
        0.0,
    );
    ocp.set_problem(top(), xt);
    let mut traj = crate::ocp::Trajectory {
        xs: vec![top(); 21],
        us: vec![arm_model::Input::new(1.0, -0.5); 20],
    };
    assert!(ocp.linearize(&traj));
    ocp.fill_qp(&traj, None);
    let mut solver = RiccatiQp::new(ocp.stage_qp()).unwrap();
    let first = solver.solve(ocp.qp());
    assert_eq!(first.status, QpStatus::Solved);
    let (d, y) = (solver.primal().to_vec(), solver.dual().to_vec());
    // Again from its own multipliers (and z = 0, not its solution).
    solver.warm_start(&y);
    let again = solver.solve(ocp.qp());
    assert_eq!(again.status, QpStatus::Solved);
    assert!(
        2 * again.iterations <= first.iterations,
        "{} iterations, {} cold",
        again.iterations,
        first.iterations
    );
    // The next SQP iterate (full step) and its QP with the exact Hessian at y: the same
    // solution as a cold start. (Far from the optimum, as here, a warm start can take more
    // iterations than a cold one; along the closed loops it takes about half:
    // tests/nmpc_solver.rs.)
    for k in 0..=20 {
        for i in 0..4 {
            traj.xs[k][i] += d[4 * k + i];
        }
    }
    for k in 0..20 {
        for j in 0..2 {
            traj.us[k][j] += d[4 * 21 + 2 * k + j];
        }
    }
    assert!(ocp.linearize(&traj));
    ocp.fill_qp(&traj, Some(&y));
    let mut cold = RiccatiQp::new(ocp.stage_qp()).unwrap();
    let c = cold.solve(ocp.qp());
    solver.warm_start(&y);
    let w = solver.solve(ocp.qp());
    assert_eq!((c.status, w.status), (QpStatus::Solved, QpStatus::Solved));
    let gap = |a: &[f64], b: &[f64]| {
        let size = a.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        a.iter()
            .zip(b)
            .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
            / size
    };
    assert!(gap(cold.primal(), solver.primal()) <= 1e-6);
    // The warm start is used once: the next solve is cold again (the same iterations).
    assert_eq!(solver.solve(ocp.qp()).iterations, c.iterations);
    // Nonsense multipliers: still the solution (from the warm start or the cold retry).
    solver.warm_start(&vec![1e12; y.len()]);
    assert_eq!(solver.solve(ocp.qp()).status, QpStatus::Solved);
    assert!(gap(cold.primal(), solver.primal()) <= 1e-6);
    // A floor of 0 turns warm starts off.
    let mut off = RiccatiQp::with_options(
        ocp.stage_qp(),
        RiccatiOptions {
            warm_start_floor: 0.0,
            ..RiccatiOptions::default()
        },
    )
    .unwrap();
    off.warm_start(&y);
    assert_eq!(off.solve(ocp.qp()).iterations, c.iterations);
}

/// The cone's kernels: the Nesterov-Todd scaling maps s and the multipliers to the same lam,
/// the arrow solve inverts the Jordan product, and the step to the boundary lands on it.
#[test]
fn second_order_cone_kernels() {
    let s = [2.0, 0.3, -1.1, 0.4, 0.2];
    let y = [1.5, -0.9, 0.2, 0.1, -0.6];
    let mut c = SocBlock {
        lo: 0,
        dim: 5,
        stage: 0,
        ptr: vec![0; 6],
        ent: Vec::new(),
        val: Vec::new(),
        w: vec![0.0; 25],
        winv: vec![0.0; 25],
        w2: vec![0.0; 25],
        lam: vec![0.0; 5],
        d: vec![0.0; 5],
        u: vec![0.0; 5],
        v: vec![0.0; 5],
    };
    assert!(c.scale(&s, &y, false));
    let mut wiy = [0.0; 5];
    mat_vec(&c.winv, &y, &mut wiy);
    for i in 0..5 {
        close(wiy[i], c.lam[i], 1e-12);
        for j in 0..5 {
            let wwi: f64 = (0..5).map(|t| c.w[i * 5 + t] * c.winv[t * 5 + j]).sum();
            close(wwi, f64::from(u8::from(i == j)), 1e-12);
        }
    }
    let (mut x, mut back) = ([0.0; 5], [0.0; 5]);
    arrow_solve(&c.lam, &y, &mut x);
    jordan(&c.lam, &x, &mut back);
    for i in 0..5 {
        close(back[i], y[i], 1e-12);
    }
    let ds = [-3.0, 0.5, 0.5, 0.0, 1.0];
    let a = soc_step(&s, &ds);
    let at: Vec<f64> = s.iter().zip(&ds).map(|(u, d)| u + a * d).collect();
    close(soc_min_eig(&at), 0.0, 1e-12);
    assert!(soc_min_eig(&s) > 0.0);
    // A direction into the cone's interior: no boundary.
    assert_eq!(soc_step(&s, &[1.0, 0.0, 0.0, 0.0, 0.0]), f64::INFINITY);
    // Outside the cone: refused.
    assert!(!c.scale(&[1.0, 2.0, 0.0, 0.0, 0.0], &y, false));
}

#[test]
fn newton_direction_solves_the_linearised_kkt() {
    let s = paper_a(3, Integrator::Euler, Convention::Absolute);
    let mut ocp = Ocp::new(&s);
    let x0 = State::new(1.5, 0.1, 1.4, -0.2);
    ocp.set_problem(x0, State::new(4.7, 0.0, 4.7, 0.0));
    let traj = crate::ocp::Trajectory {
        xs: vec![x0; 4],
        us: vec![arm_model::Input::new(0.3, -0.2); 3],
    };
    ocp.linearize(&traj);
    ocp.fill_qp(&traj, None);
    let qp = ocp.qp().clone();
    let mut r = RiccatiQp::new(ocp.stage_qp()).unwrap();
    // A random-ish interior point.
    for j in 0..qp.n() {
        r.z[j] = 0.1 * ((j * 7 % 5) as f64 - 2.0);
    }
    for i in 0..qp.m() {
        r.y[i] = 0.3 + 0.1 * ((i * 3 % 7) as f64);
        r.s[i] = if r.is_ineq[i] {
            0.5 + 0.1 * ((i * 5 % 3) as f64)
        } else {
            0.0
        };
        r.rc[i] = if r.is_ineq[i] {
            0.2 * (i % 4) as f64
        } else {
            0.0
        };
    }
    r.residuals(&qp, true);
    r.load_blocks(&qp);
    assert!(r.factor(&qp, None));
    r.direction();
    // P dz + A' dy + r_d = 0
    let n = qp.n();
    let mut e = r.rd.clone();
    for j in 0..n {
        for k in qp.p.colptr[j]..qp.p.colptr[j + 1] {
            let i = qp.p.rowval[k];
            e[i] += qp.p.nzval[k] * r.dz[j];
            if i != j {
                e[j] += qp.p.nzval[k] * r.dz[i];
            }
        }
    }
    qp.a.add_transpose_times(&r.dy, &mut e);
    // Relative to the residual it cancels (the slack columns' holds rho = 1e6).
    let worst = e
        .iter()
        .zip(&r.rd)
        .fold(0.0f64, |m, (v, d)| m.max(v.abs() / (1.0 + d.abs())));
    let mut ad = vec![0.0; qp.m()];
    qp.a.add_times(&r.dz, &mut ad);
    let mut wp = 0.0f64;
    let mut wc = 0.0f64;
    for i in 0..qp.m() {
        if r.is_ineq[i] {
            wp = wp.max((ad[i] + r.ds[i] + r.rp[i]).abs());
            wc = wc.max((r.y[i] * r.ds[i] + r.s[i] * r.dy[i] + r.rc[i]).abs());
        } else {
            wp = wp.max((ad[i] + r.rp[i]).abs());
        }
    }
    assert!(
        worst < 1e-7 && wp < 1e-9 && wc < 1e-9,
        "dual {worst} primal {wp} comp {wc} {e:?}"
    );
}
