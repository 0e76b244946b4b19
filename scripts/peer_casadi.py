"""CasADi + IPOPT peer of arm_nmpc: the same OCPs (DESIGN.md section 4), solved in the same closed loop.

This is what a user would otherwise pick for the two-link arm: a multiple-shooting NLP in CasADi SX,
solved by IPOPT (exact Hessian, MUMPS), built once and re-solved every dt = 0.1 s from the measured
state of an accurate plant (scipy DOP853, rtol 1e-10, zero-order hold on u). ``scripts/bench_peer.py``
prints its numbers beside ours.

Model: point masses M1, M2 at the link ends (paper eqs 1-7). The equations of motion are derived here
from the Lagrangian with CasADi's symbolic Jacobians (not copied from the paper's eqs 8-9, which have
typos); ``design_rhs`` is an independent numpy transcription of the equations printed in DESIGN.md
section 2 and drives the plant, so the two are checked against each other (``model_mismatch``).

OCP (approach A; B adds the terminal constraint)::

    decision w = (x_0, u_0, x_1, u_1, ..., u_{N-1}, x_N)       parameters p = (x_meas, x_target_equiv)
    min  sum_{k=0..N} e_k' Q e_k + sum_{k=0..N-1} u_k' R u_k    e_k = x_k - x_target_equiv
    s.t. x_0 = x_meas                                           (equality in g)
         x_{k+1} = F(x_k, u_k)                                  F = Euler (paper) | RK4
         |u_k| <= u_max                                         (variable bounds)
         |omega_k| <= omega_max, d^2 - r^2 >= 0, k = 1..N        (bounds; g, per link per circle)
         |e_N|^2 <= eps                                         (approach B only)

The equivalent target (``target + 2 pi k`` per joint) is chosen before every solve, nearest to the
terminal state of the warm-start trajectory, and passed in ``p``; the solver is never rebuilt.

Example::

    setup = build_ocp("A", N=20, q=(15, 0, 15, 0), r=(2, 1))
    run = closed_loop(setup, PAPER_X0, stop_time=30.0)
    print(summarize(run["steps"], setup))
"""

import math
import time

import casadi as ca
import numpy as np
import obstacle
from scipy.integrate import solve_ivp

PAPER_PARAMS = {"L1": 1.0, "L2": 1.0, "M1": 1.0, "M2": 1.0, "g": 9.81}
PAPER_OBSTACLES = ((0.75, 0.0, 0.4),)
PAPER_DT = 0.1
PAPER_U_MAX = 10.0
PAPER_OMEGA_MAX = 5.0
PAPER_X0 = (math.pi / 2, 0.0, math.pi / 2, 0.0)
PAPER_TARGET = (-math.pi / 2, -math.pi / 2)
CONVERGENCE_TOL = 0.05
# The swing down and its overshoot happen in the first seconds; after it most solves are 3-iteration
# re-solves near the target, which would dominate a whole-run median.
TRANSIENT_WINDOW = 5.0
TWO_PI = 2.0 * math.pi

# Exact Hessian and MUMPS are IPOPT's defaults, set explicitly so the benchmark says what it ran.
# acceptable_* stay at IPOPT's defaults (acceptable_tol 1e-6, 15 acceptable iterations), so a
# "Solved_To_Acceptable_Level" can appear and is reported as inexact (status 1), not as solved.
IPOPT_OPTIONS = {
    "ipopt.hessian_approximation": "exact",
    "ipopt.linear_solver": "mumps",
    "ipopt.print_level": 0,
    "ipopt.tol": 1e-8,
    "ipopt.max_iter": 500,
    "ipopt.sb": "yes",
    "print_time": False,
    "error_on_fail": False,
}
# Without warm_start_init_point IPOPT ignores lam_x0 / lam_g0 and re-initialises the duals; with it,
# the bound pushes must be small or the shifted primal is pushed away from active bounds again.
IPOPT_WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_slack_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-4,
}

# FMU status encoding of arm_nmpc (DESIGN.md section 5), applied to IPOPT's return_status.
STATUS_SOLVED = 0
STATUS_INEXACT = 1
STATUS_INFEASIBLE = 2
STATUS_FAILURE = 3
_IPOPT_STATUS = {
    "Solve_Succeeded": STATUS_SOLVED,
    "Solved_To_Acceptable_Level": STATUS_INEXACT,
    "Maximum_Iterations_Exceeded": STATUS_INEXACT,
    "Maximum_CpuTime_Exceeded": STATUS_INEXACT,
    "Maximum_WallTime_Exceeded": STATUS_INEXACT,
    "Infeasible_Problem_Detected": STATUS_INFEASIBLE,
    "Restoration_Failed": STATUS_INFEASIBLE,
}


def status_code(return_status):
    """Map an IPOPT return_status string to the arm_nmpc status integer (0 solved .. 3 failure)."""
    return _IPOPT_STATUS.get(return_status, STATUS_FAILURE)


def wrap_angle(a):
    """Wrap angles to (-pi, pi]."""
    a = np.asarray(a, dtype=float)
    return a - TWO_PI * np.ceil((a - math.pi) / TWO_PI)


def default_target(convention="absolute"):
    """Target state of the paper (straight down, at rest) in the given convention."""
    if convention == "absolute":
        return np.array([-math.pi / 2, 0.0, -math.pi / 2, 0.0])
    return np.array([-math.pi / 2, 0.0, 0.0, 0.0])


def default_x0(convention="absolute"):
    """Start state of the paper (straight up, at rest) in the given convention."""
    if convention == "absolute":
        return np.array(PAPER_X0)
    return np.array([math.pi / 2, 0.0, 0.0, 0.0])


def _check_convention(convention):
    if convention not in ("absolute", "relative"):
        raise ValueError(f"convention must be 'absolute' or 'relative', was {convention!r}")


# --------------------------------------------------------------------------- model (CasADi SX)


def _link_angles(th1, th2, convention):
    """Absolute angles of link 1 and link 2."""
    return th1, (th2 if convention == "absolute" else th1 + th2)


def lagrangian_model(params=PAPER_PARAMS, convention="absolute"):
    """Continuous dynamics xdot = f(x, u) and gravity forces G(q), derived from the Lagrangian.

    Returns (f, gravity) as CasADi Functions. ``u`` are the generalised forces of the chosen
    coordinates: of (theta1, theta2 absolute) for "absolute", the joint torques for "relative"
    (joint torques do virtual work on the relative angles, so they are their generalised forces).
    """
    _check_convention(convention)
    l1, l2, m1, m2, g = (params[k] for k in ("L1", "L2", "M1", "M2", "g"))
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    q = ca.vertcat(x[0], x[2])
    qd = ca.vertcat(x[1], x[3])
    phi1, phi2 = _link_angles(q[0], q[1], convention)
    elbow = l1 * ca.vertcat(ca.cos(phi1), ca.sin(phi1))
    tip = elbow + l2 * ca.vertcat(ca.cos(phi2), ca.sin(phi2))
    v_elbow = ca.jtimes(elbow, q, qd)
    v_tip = ca.jtimes(tip, q, qd)
    kinetic = 0.5 * m1 * ca.dot(v_elbow, v_elbow) + 0.5 * m2 * ca.dot(v_tip, v_tip)
    potential = g * (m1 * elbow[1] + m2 * tip[1])
    lag = kinetic - potential
    # Euler-Lagrange: d/dt(dL/dqd) - dL/dq = u, with d/dt(dL/dqd) = M qdd + (d(dL/dqd)/dq) qd.
    momentum = ca.gradient(lag, qd)
    mass = ca.jacobian(momentum, qd)
    rhs = u - ca.mtimes(ca.jacobian(momentum, q), qd) + ca.gradient(lag, q)
    det = mass[0, 0] * mass[1, 1] - mass[0, 1] * mass[1, 0]
    qdd0 = (mass[1, 1] * rhs[0] - mass[0, 1] * rhs[1]) / det
    qdd1 = (mass[0, 0] * rhs[1] - mass[1, 0] * rhs[0]) / det
    xdot = ca.simplify(ca.vertcat(x[1], qdd0, x[3], qdd1))
    f = ca.Function("arm_f", [x, u], [xdot], ["x", "u"], ["xdot"])
    gravity = ca.Function("arm_gravity", [x], [ca.gradient(potential, q)], ["x"], ["G"])
    return f, gravity


def design_rhs(x, u, params=PAPER_PARAMS, convention="absolute"):
    """xdot from the equations printed in DESIGN.md section 2 (numpy; the plant's right-hand side)."""
    l1, l2, m1, m2, g = (params[k] for k in ("L1", "L2", "M1", "M2", "g"))
    th1, w1, th2, w2 = x
    if convention == "absolute":
        c, s = math.cos(th1 - th2), math.sin(th1 - th2)
        m11, m12, m22 = (m1 + m2) * l1 * l1, m2 * l1 * l2 * c, m2 * l2 * l2
        b1 = u[0] - m2 * l1 * l2 * s * w2 * w2 - (m1 + m2) * g * l1 * math.cos(th1)
        b2 = u[1] + m2 * l1 * l2 * s * w1 * w1 - m2 * g * l2 * math.cos(th2)
    else:
        c2, s2 = math.cos(th2), math.sin(th2)
        c12 = math.cos(th1 + th2)
        m11 = (m1 + m2) * l1 * l1 + m2 * l2 * l2 + 2 * m2 * l1 * l2 * c2
        m12 = m2 * l2 * l2 + m2 * l1 * l2 * c2
        m22 = m2 * l2 * l2
        b1 = u[0] + m2 * l1 * l2 * s2 * (2 * w1 * w2 + w2 * w2) - (m1 + m2) * g * l1 * math.cos(th1)
        b1 -= m2 * g * l2 * c12
        b2 = u[1] - m2 * l1 * l2 * s2 * w1 * w1 - m2 * g * l2 * c12
    det = m11 * m22 - m12 * m12
    return np.array([w1, (m22 * b1 - m12 * b2) / det, w2, (m11 * b2 - m12 * b1) / det])


def model_mismatch(params=PAPER_PARAMS, convention="absolute", samples=200, seed=0):
    """Max |f_lagrangian - design_rhs| over random states and inputs (should be ~1e-12)."""
    f, _ = lagrangian_model(params, convention)
    rng = np.random.default_rng(seed)
    worst = 0.0
    for _ in range(samples):
        x = rng.uniform([-7, -5, -7, -5], [7, 5, 7, 5])
        u = rng.uniform(-10, 10, 2)
        a = np.asarray(f(x, u)).ravel()
        worst = max(worst, float(np.max(np.abs(a - design_rhs(x, u, params, convention)))))
    return worst


def discrete_step(f, dt, integrator="euler"):
    """x_{k+1} = F(x_k, u_k) as a CasADi Function: forward Euler (paper) or classical RK4."""
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    if integrator == "euler":
        xn = x + dt * f(x, u)
    elif integrator == "rk4":
        k1 = f(x, u)
        k2 = f(x + dt / 2 * k1, u)
        k3 = f(x + dt / 2 * k2, u)
        k4 = f(x + dt * k3, u)
        xn = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    else:
        raise ValueError(f"integrator must be 'euler' or 'rk4', was {integrator!r}")
    return ca.Function("arm_F", [x, u], [xn], ["x", "u"], ["x_next"])


def clearance_sq_sx(x, obstacles, params=PAPER_PARAMS, convention="absolute"):
    """d^2 - r^2 per link per circle (SX), exact point-to-segment distance (DESIGN.md section 3)."""
    l1, l2 = params["L1"], params["L2"]
    phi1, phi2 = _link_angles(x[0], x[2], convention)
    e1 = ca.vertcat(ca.cos(phi1), ca.sin(phi1))
    e2 = ca.vertcat(ca.cos(phi2), ca.sin(phi2))
    origin = ca.DM.zeros(2)
    elbow = l1 * e1
    out = []
    for cx, cy, rad in obstacles:
        c = ca.DM([cx, cy])
        for p, e, length in ((origin, e1, l1), (elbow, e2, l2)):
            s = ca.fmin(ca.fmax(ca.dot(c - p, e), 0.0), length)
            d = p + s * e - c
            out.append(ca.dot(d, d) - rad * rad)
    return ca.vertcat(*out)


def pair_clearances_np(xs, obstacles, params=PAPER_PARAMS, convention="absolute"):
    """Clearance d - r [m] of each (circle, link) pair for states xs (n x 4): an n x 2*circles array."""
    return obstacle.pair_clearances(xs, obstacles, params["L1"], params["L2"], convention != "absolute")


def clearance_np(xs, obstacles, params=PAPER_PARAMS, convention="absolute"):
    """Whole-body clearance d - r [m] (min over both links and all circles) for states xs (n x 4)."""
    return obstacle.clearance(xs, obstacles, params["L1"], params["L2"], convention != "absolute")


# --------------------------------------------------------------------------- OCP


def _vec2(v, name):
    a = np.broadcast_to(np.asarray(v, dtype=float), (2,)).copy()
    if np.any(~np.isfinite(a)) or np.any(a <= 0):
        raise ValueError(f"{name} must be finite and > 0, was {v}")
    return a


def build_ocp(
    approach="A",
    N=20,
    q=(15.0, 0.0, 15.0, 0.0),
    r=(2.0, 1.0),
    eps=0.01,
    u_max=PAPER_U_MAX,
    omega_max=PAPER_OMEGA_MAX,
    dt=PAPER_DT,
    integrator="euler",
    obstacles=PAPER_OBSTACLES,
    state_constraints=True,
    target=None,
    params=PAPER_PARAMS,
    convention="absolute",
    warm_start_duals=True,
    ipopt_options=None,
):
    """Build the multiple-shooting NLP once and return a setup dict holding the IPOPT solver.

    ``target`` is the 4-state target (default: the paper's, straight down at rest); its angles are
    replaced per solve by the equivalent representative passed in ``p``. ``state_constraints=False``
    drops the obstacle and speed constraints (paper failure case 1). Two IPOPT instances of the same
    NLP are built here, once: "solver_cold" (IPOPT's default initialisation; used for the first solve
    and after a solve that did not succeed, whose duals are no start point) and "solver" (with
    warm_start_init_point, fed the shifted duals). With warm_start_duals=False both are the cold one
    and only the primal is shifted. The setup dict carries the solvers,
    the bounds, the index layout of w and g, and everything closed_loop and summarize need.
    """
    _check_convention(convention)
    if approach not in ("A", "B"):
        raise ValueError(f"approach must be 'A' or 'B', was {approach!r}")
    if int(N) != N or N < 1:
        raise ValueError(f"horizon must be >= 1, was {N}")
    N = int(N)
    q = np.asarray(q, dtype=float)
    r = np.asarray(r, dtype=float)
    if q.shape != (4,) or np.any(~np.isfinite(q)) or np.any(q < 0):
        raise ValueError(f"q must be 4 finite weights >= 0, was {q}")
    if r.shape != (2,) or np.any(~np.isfinite(r)) or np.any(r <= 0):
        raise ValueError(f"r must be 2 finite weights > 0, was {r}")
    if approach == "B" and not (eps >= 0 and math.isfinite(eps)):
        raise ValueError(f"eps must be finite and >= 0, was {eps}")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt must be finite and > 0, was {dt}")
    u_max = _vec2(u_max, "u_max")
    omega_max = _vec2(omega_max, "omega_max")
    target = default_target(convention) if target is None else np.asarray(target, dtype=float)
    if target.shape != (4,):
        raise ValueError(f"target must be a 4-state, was {target}")
    obstacles = tuple(tuple(float(v) for v in ob) for ob in obstacles)

    f, gravity = lagrangian_model(params, convention)
    step = discrete_step(f, dt, integrator)
    Q = ca.diag(ca.DM(q))
    R = ca.diag(ca.DM(r))

    X = [ca.SX.sym(f"x{k}", 4) for k in range(N + 1)]
    U = [ca.SX.sym(f"u{k}", 2) for k in range(N)]
    p = ca.SX.sym("p", 8)
    x_meas, x_ref = p[0:4], p[4:8]

    w, lbw, ubw = [], [], []
    free = np.full(4, np.inf)
    speed = np.array([np.inf, omega_max[0], np.inf, omega_max[1]])
    if not state_constraints:
        speed = free
    for k in range(N):
        w += [X[k], U[k]]
        xb = free if k == 0 else speed
        lbw += list(-xb) + list(-u_max)
        ubw += list(xb) + list(u_max)
    w.append(X[N])
    lbw += list(-speed)
    ubw += list(speed)

    # g is laid out in per-stage blocks (defect k, path at node k+1) so duals shift block-wise.
    n_path = 2 * len(obstacles) if state_constraints else 0
    g, lbg, ubg = [X[0] - x_meas], [0.0] * 4, [0.0] * 4
    cost = 0
    for k in range(N):
        e = X[k] - x_ref
        cost += ca.mtimes([e.T, Q, e]) + ca.mtimes([U[k].T, R, U[k]])
        g.append(X[k + 1] - step(X[k], U[k]))
        lbg += [0.0] * 4
        ubg += [0.0] * 4
        if n_path:
            g.append(clearance_sq_sx(X[k + 1], obstacles, params, convention))
            lbg += [0.0] * n_path
            ubg += [np.inf] * n_path
    e_n = X[N] - x_ref
    cost += ca.mtimes([e_n.T, Q, e_n])
    n_term = 0
    if approach == "B":
        g.append(ca.dot(e_n, e_n))
        lbg.append(-np.inf)
        ubg.append(float(eps))
        n_term = 1

    nlp = {"x": ca.vertcat(*w), "p": p, "f": cost, "g": ca.vertcat(*g)}
    opts = dict(IPOPT_OPTIONS)
    if ipopt_options:
        opts.update(ipopt_options)
    cold = ca.nlpsol("peer_cold", "ipopt", nlp, opts)
    warm = cold
    if warm_start_duals:
        opts = {**opts, **IPOPT_WARM_START_OPTIONS, **(ipopt_options or {})}
        warm = ca.nlpsol("peer_warm", "ipopt", nlp, opts)
    cost_fn = ca.Function("ocp_cost", [nlp["x"], p], [cost])
    return {
        "approach": approach,
        "N": N,
        "q": q,
        "r": r,
        "eps": float(eps),
        "u_max": u_max,
        "omega_max": omega_max,
        "dt": float(dt),
        "integrator": integrator,
        "obstacles": obstacles,
        "state_constraints": bool(state_constraints),
        "target": target,
        "params": dict(params),
        "convention": convention,
        "warm_start_duals": bool(warm_start_duals),
        "ipopt_options": opts,
        "solver": warm,
        "solver_cold": cold,
        "cost_fn": cost_fn,
        "gravity": gravity,
        "step": step,
        "lbx": np.array(lbw),
        "ubx": np.array(ubw),
        "lbg": np.array(lbg),
        "ubg": np.array(ubg),
        "n_w": 6 * N + 4,
        "n_g": len(lbg),
        "g_block": 4 + n_path,
        "n_term": n_term,
    }


def unpack(setup, w):
    """Split the decision vector into states (N+1 x 4) and inputs (N x 2)."""
    N = setup["N"]
    w = np.asarray(w, dtype=float).ravel()
    xs = np.vstack([w[6 * k : 6 * k + 4] for k in range(N)] + [w[6 * N : 6 * N + 4]])
    us = np.vstack([w[6 * k + 4 : 6 * k + 6] for k in range(N)])
    return xs, us


def first_solve(setup):
    """IPOPT's cold solve of the OCP from the default start and the interpolation guess: (return
    status, objective, xs, us)."""
    x0 = default_x0(setup["convention"])
    xs, us = interpolation_guess(setup, x0)
    x_ref = equivalent_target(setup["target"], xs[-1])
    solver = setup["solver_cold"]
    sol = solver(x0=pack(setup, xs, us), p=np.r_[x0, x_ref], lbx=setup["lbx"], ubx=setup["ubx"],
                 lbg=setup["lbg"], ubg=setup["ubg"])
    return (solver.stats()["return_status"], float(sol["f"]), *unpack(setup, sol["x"]))


def pack(setup, xs, us):
    """Inverse of unpack."""
    N = setup["N"]
    w = np.empty(setup["n_w"])
    for k in range(N):
        w[6 * k : 6 * k + 4] = xs[k]
        w[6 * k + 4 : 6 * k + 6] = us[k]
    w[6 * N : 6 * N + 4] = xs[N]
    return w


def equivalent_target(target, reference):
    """Target with each angle moved by 2 pi k to the representative nearest to reference's angles."""
    t = np.array(target, dtype=float)
    for j in (0, 2):
        t[j] += TWO_PI * round((reference[j] - t[j]) / TWO_PI)
    return t


def interpolation_guess(setup, x0):
    """Counter-clockwise straight-line guess from x0 to the target lift, inputs = holding torque.

    theta1 goes to the counter-clockwise lift (the smallest target + 2 pi k >= theta1(0)), since
    link 1 cannot pass the obstacle clockwise; theta2 to the nearest lift, ties going counter-clockwise.
    Velocities are the constant slope of the line (zero at the ends).
    """
    N, dt, target = setup["N"], setup["dt"], setup["target"]
    x0 = np.asarray(x0, dtype=float)
    lift = np.array(target, dtype=float)
    lift[0] += TWO_PI * math.ceil((x0[0] - lift[0]) / TWO_PI - 1e-12)
    lift[2] += TWO_PI * math.floor((x0[2] - lift[2]) / TWO_PI + 0.5 + 1e-12)
    xs = np.zeros((N + 1, 4))
    slope = (lift[[0, 2]] - x0[[0, 2]]) / (N * dt)
    slope = np.clip(slope, -setup["omega_max"], setup["omega_max"])
    for k in range(N + 1):
        s = k / N
        xs[k, [0, 2]] = x0[[0, 2]] + s * (lift[[0, 2]] - x0[[0, 2]])
        xs[k, [1, 3]] = slope if 0 < k < N else 0.0
    xs[0] = x0
    us = np.array([np.asarray(setup["gravity"](xs[k])).ravel() for k in range(N)])
    us = np.clip(us, -setup["u_max"], setup["u_max"])
    return xs, us


# arm_nmpc's controller::BRAKING_GAIN [N m s/rad]: the warm start's new last stage is the same.
BRAKING_GAIN = 2.0


def braking_input(setup, x):
    """Holding torque at x minus BRAKING_GAIN * omega, clipped to the limits (arm_nmpc's)."""
    hold = np.asarray(setup["gravity"](x)).ravel()
    return np.clip(hold - BRAKING_GAIN * np.array([x[1], x[3]]), -setup["u_max"], setup["u_max"])


# arm_nmpc's SolverOptions::slack_penalty and terminal_penalty: the tail choice prices violations so.
SLACK_PENALTY = 1e6
TERMINAL_PENALTY = 1e5


def _tail_score(setup, u, x_new, x_ref):
    """arm_nmpc's Nmpc::choose_tail score of a new last stage: the cost terms it changes (u' R u of
    the last input, e' Q e of the new terminal state) plus the penalised violations at the new
    terminal node (speed, each link-circle pair, approach B's terminal cone)."""
    e = x_new - x_ref
    score = float(u @ (setup["r"] * u) + e @ (setup["q"] * e))
    if setup["state_constraints"]:
        over = np.maximum(np.abs(x_new[[1, 3]]) - setup["omega_max"], 0.0).sum()
        pairs = pair_clearances_np(x_new, setup["obstacles"], setup["params"], setup["convention"])
        over += np.maximum(-pairs, 0.0).sum()
        score += SLACK_PENALTY * over
    if setup["approach"] == "B":
        score += TERMINAL_PENALTY * max(np.linalg.norm(e) - math.sqrt(setup["eps"]), 0.0)
    return score


def _shift(setup, w, lam_x, lam_g):
    """Shift primal and duals one stage forward, as arm_nmpc does: the new last stage is the braking
    or the holding input at the old terminal state, whichever scores lower (``_tail_score``; ties
    brake), and the new terminal state is F of it; the duals repeat the last stage's."""
    N, nb = setup["N"], setup["g_block"]
    w_new = np.empty_like(w)
    w_new[: 6 * (N - 1)] = w[6 : 6 * N]
    x_end = w[6 * N : 6 * N + 4]
    u_brake = braking_input(setup, x_end)
    x_brake = np.asarray(setup["step"](x_end, u_brake)).ravel()
    x_ref = equivalent_target(setup["target"], x_brake)
    u_end, x_new = u_brake, x_brake
    u_hold = np.clip(np.asarray(setup["gravity"](x_end)).ravel(), -setup["u_max"], setup["u_max"])
    x_hold = np.asarray(setup["step"](x_end, u_hold)).ravel()
    if np.all(np.isfinite(x_hold)) and _tail_score(setup, u_hold, x_hold, x_ref) < _tail_score(
        setup, u_brake, x_brake, x_ref
    ):
        u_end, x_new = u_hold, x_hold
    w_new[6 * (N - 1) : 6 * (N - 1) + 4] = x_end
    w_new[6 * (N - 1) + 4 : 6 * N] = u_end
    w_new[6 * N :] = x_new
    lx = np.empty_like(lam_x)
    lx[: 6 * (N - 1)] = lam_x[6 : 6 * N]
    lx[6 * (N - 1) : 6 * (N - 1) + 4] = lam_x[6 * N : 6 * N + 4]
    lx[6 * (N - 1) + 4 : 6 * N] = lam_x[6 * (N - 1) + 4 : 6 * N]
    lx[6 * N :] = lam_x[6 * N :]
    lg = lam_g.copy()
    stages = lam_g[4 : 4 + N * nb]
    lg[4 : 4 + (N - 1) * nb] = stages[nb:]
    lg[4 + (N - 1) * nb : 4 + N * nb] = stages[(N - 1) * nb :]
    return w_new, lx, lg


# --------------------------------------------------------------------------- plant and closed loop


def plant_step(x, u, dt, params=PAPER_PARAMS, convention="absolute", obstacles=PAPER_OBSTACLES):
    """Integrate the accurate plant over one dt with u held; return (x_next, min dense clearance).

    Clearance is sampled every 1 ms of the dense output (both ends included).
    """
    u = np.asarray(u, dtype=float)
    sol = solve_ivp(
        lambda _t, y: design_rhs(y, u, params, convention),
        (0.0, dt),
        np.asarray(x, dtype=float),
        method="DOP853",
        rtol=1e-10,
        atol=1e-10,
        dense_output=True,
    )
    if not sol.success:
        raise RuntimeError(f"plant integration failed: {sol.message}")
    n = max(int(round(dt / 1e-3)), 1)
    ts = np.linspace(0.0, dt, n + 1)
    clear = float(np.min(clearance_np(sol.sol(ts).T, obstacles, params, convention)))
    return sol.y[:, -1].copy(), clear


def closed_loop(setup, x0, stop_time, initial_guess=None, record_plans=False):
    """Run the NMPC loop on the accurate plant from x0 for stop_time seconds.

    initial_guess: optional (states (N+1) x 4, inputs N x 2) for the first solve; default
    interpolation_guess. Returns {"steps": [...], "x_final": [...], "t_final": ...}; each step holds
    t, x (measurement), u (applied), status (0..3), ipopt_status, success, warm_duals (which IPOPT
    instance ran), iterations, solve_time
    (wall time of the solver call only) [s], cost (OCP objective at the returned point),
    clearance (min dense plant clearance over the step) [m], target (equivalent target used), and
    with record_plans the OCP solution as plan_x ((N+1) x 4) and plan_u (N x 2).
    """
    dt = setup["dt"]
    n_steps = int(round(stop_time / dt))
    x = np.asarray(x0, dtype=float).copy()
    if initial_guess is None:
        xs, us = interpolation_guess(setup, x)
    else:
        xs = np.asarray(initial_guess[0], dtype=float)
        us = np.asarray(initial_guess[1], dtype=float)
        if xs.shape != (setup["N"] + 1, 4) or us.shape != (setup["N"], 2):
            raise ValueError(
                f"initial_guess must be ((N+1) x 4, N x 2) = (({setup['N'] + 1}, 4), "
                f"({setup['N']}, 2)), was ({xs.shape}, {us.shape})"
            )
    w = pack(setup, xs, us)
    lam_x = np.zeros(setup["n_w"])
    lam_g = np.zeros(setup["n_g"])
    steps = []
    duals_ok = False
    for k in range(n_steps):
        t = k * dt
        x_ref = equivalent_target(setup["target"], w[6 * setup["N"] : 6 * setup["N"] + 4])
        p = np.concatenate([x, x_ref])
        args = {
            "x0": w,
            "p": p,
            "lbx": setup["lbx"],
            "ubx": setup["ubx"],
            "lbg": setup["lbg"],
            "ubg": setup["ubg"],
            "lam_x0": lam_x,
            "lam_g0": lam_g,
        }
        solver = setup["solver"] if duals_ok else setup["solver_cold"]
        t0 = time.perf_counter()
        sol = solver(**args)
        solve_time = time.perf_counter() - t0
        stats = solver.stats()
        w_sol = np.asarray(sol["x"]).ravel()
        u0 = np.clip(w_sol[4:6], -setup["u_max"], setup["u_max"])
        x_next, clear = plant_step(
            x, u0, dt, setup["params"], setup["convention"], setup["obstacles"]
        )
        ret = stats.get("return_status", "unknown")
        duals_ok = status_code(ret) <= STATUS_INEXACT
        steps.append(
            {
                "t": t,
                "x": x.tolist(),
                "u": u0.tolist(),
                "status": status_code(ret),
                "ipopt_status": ret,
                "success": bool(stats.get("success", False)),
                "warm_duals": solver is not setup["solver_cold"],
                "iterations": int(stats.get("iter_count", -1)),
                "solve_time": solve_time,
                "cost": float(sol["f"]),
                "clearance": clear,
                "target": x_ref.tolist(),
            }
        )
        if record_plans:
            plan_x, plan_u = unpack(setup, w_sol)
            steps[-1]["plan_x"] = plan_x.tolist()
            steps[-1]["plan_u"] = plan_u.tolist()
        w, lam_x, lam_g = _shift(
            setup, w_sol, np.asarray(sol["lam_x"]).ravel(), np.asarray(sol["lam_g"]).ravel()
        )
        x = x_next
    return {"steps": steps, "x_final": x.tolist(), "t_final": n_steps * dt}


# --------------------------------------------------------------------------- metrics


def wrapped_error(x, target):
    """State error with the angle components wrapped to (-pi, pi]."""
    e = np.asarray(x, dtype=float) - np.asarray(target, dtype=float)
    e[..., [0, 2]] = wrap_angle(e[..., [0, 2]])
    return e


def replay(steps, dt, params=PAPER_PARAMS, convention="absolute", obstacles=PAPER_OBSTACLES):
    """Re-run each recorded step (x_k, u_k) on the accurate plant: per-step dense clearance, end state.

    Used so that ours and the peer are measured by the same plant code from their recorded data.
    """
    clears = []
    x_end = None
    for s in steps:
        x_end, c = plant_step(s["x"], s["u"], dt, params, convention, obstacles)
        clears.append(c)
    return np.array(clears), x_end


def summarize(steps, setup, x_final=None, replay_plant=True):
    """Metrics of one closed-loop run (ours or the peer's), as a dict.

    solve_time median / p95 / max [s], also over the swing (t < TRANSIENT_WINDOW) and over the steps
    whose status != 0; converged_at: earliest step time from which the wrapped error
    norm stays < 0.05 through the end (None if not converged at the end); closed_loop_cost:
    sum over steps of e'Qe + u'Ru (wrapped e); min_clearance [m] (dense, from replay); failed
    solves (status != 0) with a per-status breakdown.
    """
    target, dt = setup["target"], setup["dt"]
    xs = np.array([s["x"] for s in steps], dtype=float)
    us = np.array([s["u"] for s in steps], dtype=float)
    times = np.array([s["solve_time"] for s in steps], dtype=float)
    status = np.array([int(s["status"]) for s in steps])
    iters = np.array([int(s.get("iterations", -1)) for s in steps])
    if replay_plant:
        clears, x_end = replay(steps, dt, setup["params"], setup["convention"], setup["obstacles"])
    else:
        clears = np.array([s["clearance"] for s in steps], dtype=float)
        x_end = None
    if x_final is None:
        x_final = x_end
    err = wrapped_error(xs, target)
    q, r = setup["q"], setup["r"]
    cl_cost = float(np.sum(err * err * q) + np.sum(us * us * r))
    norms = np.linalg.norm(err, axis=1)
    conv_at = None
    final_ok = x_final is None or np.linalg.norm(wrapped_error(x_final, target)) < CONVERGENCE_TOL
    if final_ok:
        bad = np.nonzero(norms >= CONVERGENCE_TOL)[0]
        first = 0 if bad.size == 0 else bad[-1] + 1
        if first < len(steps):
            conv_at = float(steps[first]["t"])
    ts = np.array([s["t"] for s in steps], dtype=float)
    swing = times[ts < TRANSIENT_WINDOW - 1e-9]
    not_solved = times[status != STATUS_SOLVED]
    return {
        "steps": len(steps),
        "solve_time_median": float(np.median(times)),
        "solve_time_median_swing": float(np.median(swing)),
        "solve_time_p95_swing": float(np.percentile(swing, 95)),
        "solve_time_not_solved_median": float(np.median(not_solved)) if not_solved.size else None,
        "solve_time_not_solved_max": float(np.max(not_solved)) if not_solved.size else None,
        "solve_time_p95": float(np.percentile(times, 95)),
        "solve_time_max": float(np.max(times)),
        "solve_time_total": float(np.sum(times)),
        "iterations_median": float(np.median(iters)),
        "iterations_max": int(np.max(iters)),
        "converged": conv_at is not None,
        "converged_at": conv_at,
        "final_error": float(np.linalg.norm(wrapped_error(x_final, target))) if x_final is not None else None,
        "closed_loop_cost": cl_cost,
        "min_clearance": float(np.min(clears)),
        "failed": int(np.sum(status != STATUS_SOLVED)),
        "status_counts": {int(c): int(np.sum(status == c)) for c in range(4)},
    }


if __name__ == "__main__":
    print(f"Lagrangian vs DESIGN.md equations, absolute: {model_mismatch():.2e}")
    print(f"Lagrangian vs DESIGN.md equations, relative: {model_mismatch(convention='relative'):.2e}")
    demo = build_ocp("A", N=20)
    run = closed_loop(demo, default_x0(), stop_time=10.0)
    for key, val in summarize(run["steps"], demo, run["x_final"]).items():
        print(f"{key:>20}: {val}")
