"""The physical limit: the minimum time in which the arm can go from a start to rest at a target.

Model: the plant's continuous equations (``plant/arm_model/src/dynamics.rs``, both conventions),
inputs held over each interval ``dt`` as the FMUs couple, ``|u_i| <= u_i_max``, ``|omega_i| <=
omega_i_max`` and whole-body clearance ``d - r >= 0`` of both links from every obstacle along the
whole path. "At rest at the target" is ``|x(M dt) - x_target| <= TERMINAL_TOL`` per component (the
target representative ``target + 2 pi k`` per joint is a decision: every nearby one is tried).

Method: for a fixed number of intervals ``M``, a feasibility OCP (multiple shooting on the intervals,
``substeps`` RK4 steps inside each, CasADi + IPOPT) with the speed and clearance constraints at every
substep node, the clearance with a small margin ``NODE_MARGIN``. A free-final-time OCP (intervals
of free, equal length) estimates the time first; the scan then walks ``M`` up to the
first feasible count and down while feasible, each OCP warm-started from its neighbour's solution.
``M* - 1`` is checked with several initial guesses: its infeasibility is IPOPT's verdict on each of
them, a numerical claim, not a proof. Every accepted solution is re-simulated densely (fine RK4, a
Lipschitz bound of the clearance between the fine points, |omega| within ``OMEGA_TOL`` of its limit
between nodes); a solution that fails it is solved again with twice the substeps.

``avoidable(...)`` asks the related question of issue 20: can some input sequence within the limits
keep the whole arm clear from ``x0`` until it is at rest (anywhere clear and holdable)? ``classify``
labels every collision of a campaign result (``scripts/campaign.py``) with that answer.

    python3 scripts/min_time.py --scenario A_N20_Q15
    python3 scripts/min_time.py --x0 1.5708,0,1.5708,0 --target -1.5708,-1.5708 --obstacle 0.75,0,0.4
    python3 scripts/min_time.py --tasks scripts/min_time_tasks.toml --json-out target/min_time.json
    python3 scripts/min_time.py classify target/campaigns/monte_carlo --json-out target/avoidable.json
"""

import argparse
import itertools
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402

TASKS = cosim.ROOT / "scripts" / "min_time_tasks.toml"
#: "at rest at the target": per component, rad and rad/s
TERMINAL_TOL = 1e-3
#: clearance the OCP keeps at every substep node [m]; the dense check proves the path between them
NODE_MARGIN = 5e-3
#: what the dense check allows |omega| above its limit between substep nodes [rad/s]
OMEGA_TOL = 1e-2
#: fine steps per interval of the dense check
DENSE_STEPS = 200
TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class Arm:
    """The arm (point masses at the link ends) in one angle convention (0 absolute, 1 relative)."""

    L1: float = 1.0
    L2: float = 1.0
    M1: float = 1.0
    M2: float = 1.0
    g: float = 9.81
    convention: int = 0


@dataclass(frozen=True)
class Limits:
    u_max: tuple = (10.0, 10.0)
    omega_max: tuple = (5.0, 5.0)
    dt: float = 0.1


@dataclass
class Task:
    name: str
    x0: list
    target: list
    obstacles: list
    arm: Arm = field(default_factory=Arm)
    limits: Limits = field(default_factory=Limits)


# ---------------------------------------------------------------------------------------------- model


def dynamics(arm, x, u, m=ca):
    """``xdot = f(x, u)`` from ``M(q) qdd + h(q, qd) = u`` (``m``: ``casadi`` or ``numpy``)."""
    a = (arm.M1 + arm.M2) * arm.L1**2
    b = arm.M2 * arm.L1 * arm.L2
    d = arm.M2 * arm.L2**2
    g1 = (arm.M1 + arm.M2) * arm.g * arm.L1
    g2 = arm.M2 * arm.g * arm.L2
    q1, w1, q2, w2 = x[0], x[1], x[2], x[3]
    if arm.convention == 0:
        c, s = m.cos(q1 - q2), m.sin(q1 - q2)
        m11, m12, m22 = a, b * c, d
        h1 = b * s * w2 * w2 + g1 * m.cos(q1)
        h2 = -b * s * w1 * w1 + g2 * m.cos(q2)
    else:
        c2, s2, c12 = m.cos(q2), m.sin(q2), m.cos(q1 + q2)
        m11, m12, m22 = a + d + 2 * b * c2, d + b * c2, d
        h1 = -b * s2 * (2 * w1 * w2 + w2 * w2) + g1 * m.cos(q1) + g2 * c12
        h2 = b * s2 * w1 * w1 + g2 * c12
    r1, r2 = u[0] - h1, u[1] - h2
    det = m11 * m22 - m12 * m12
    qdd1 = (m22 * r1 - m12 * r2) / det
    qdd2 = (m11 * r2 - m12 * r1) / det
    if m is ca:
        return ca.vertcat(w1, qdd1, w2, qdd2)
    return np.array([w1, qdd1, w2, qdd2])


def holding_input(arm, q1, q2, m=np):
    """The input that holds angles (q1, q2) at rest: the gravity terms of ``h`` (``holding_input``)."""
    g1 = (arm.M1 + arm.M2) * arm.g * arm.L1
    g2 = arm.M2 * arm.g * arm.L2
    if arm.convention == 0:
        return g1 * m.cos(q1), g2 * m.cos(q2)
    c12 = m.cos(q1 + q2)
    return g1 * m.cos(q1) + g2 * c12, g2 * c12


def rk4(arm, x, u, h, m=ca):
    k1 = dynamics(arm, x, u, m)
    k2 = dynamics(arm, x + h / 2 * k1, u, m)
    k3 = dynamics(arm, x + h / 2 * k2, u, m)
    k4 = dynamics(arm, x + h * k3, u, m)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def link_angles(arm, x):
    return (x[0], x[2]) if arm.convention == 0 else (x[0], x[0] + x[2])


def clearances(arm, x, obstacles, m=ca):
    """``d - r`` of link 1 and link 2 to every circle (exact segment distance, DESIGN 3)."""
    p1, p2 = link_angles(arm, x)
    ex1, ey1 = m.cos(p1), m.sin(p1)
    ex2, ey2 = m.cos(p2), m.sin(p2)
    elbow = (arm.L1 * ex1, arm.L1 * ey1)
    clip = (lambda v, lo, hi: ca.fmin(ca.fmax(v, lo), hi)) if m is ca else np.clip
    out = []
    for cx, cy, r in obstacles:
        for (px, py), (ex, ey), length in (((0.0, 0.0), (ex1, ey1), arm.L1), (elbow, (ex2, ey2), arm.L2)):
            s = clip((cx - px) * ex + (cy - py) * ey, 0.0, length)
            wx, wy = px + s * ex - cx, py + s * ey - cy
            # the tiny term keeps the gradient finite where a link passes through a centre
            out.append(m.sqrt(wx * wx + wy * wy + 1e-12) - r)
    return out


def point_speed_bound(arm, x):
    """An upper bound of the speed of any point of the arm [m/s] (the clearance's Lipschitz constant)."""
    w1 = abs(x[1])
    w2 = abs(x[3]) if arm.convention == 0 else abs(x[1] + x[3])
    return arm.L1 * w1 + arm.L2 * w2


def simulate(task, u_seq, steps=DENSE_STEPS):
    """Dense re-simulation of held inputs: states at the interval ends, min node clearance, a lower
    bound of the clearance between fine points, max |omega_i| and the fine trajectory's end."""
    arm, dt = task.arm, task.limits.dt
    h = dt / steps
    x = np.array(task.x0, dtype=float)
    xs = [x.copy()]
    obstacles = task.obstacles
    c_prev = min(clearances(arm, x, obstacles, np), default=math.inf)
    v_prev = point_speed_bound(arm, x)
    min_node, lower = c_prev, c_prev
    wmax = np.abs(x[[1, 3]])
    for u in u_seq:
        u = np.asarray(u, dtype=float)
        for _ in range(steps):
            x = rk4(arm, x, u, h, np)
            c = min(clearances(arm, x, obstacles, np), default=math.inf)
            v = point_speed_bound(arm, x)
            min_node = min(min_node, c)
            lower = min(lower, 0.5 * (c + c_prev) - 0.5 * h * max(v, v_prev))
            wmax = np.maximum(wmax, np.abs(x[[1, 3]]))
            c_prev, v_prev = c, v
        xs.append(x.copy())
    return {"x": np.array(xs), "min_clearance": min_node, "clearance_lower_bound": lower,
            "omega_max": wmax.tolist()}


def wrapped_error(task, x_end):
    """max |x - x_target| with angles wrapped to (-pi, pi]."""
    t = task.target
    e = [x_end[0] - t[0], x_end[1], x_end[2] - t[1], x_end[3]]
    e[0] = (e[0] + math.pi) % TWO_PI - math.pi
    e[2] = (e[2] + math.pi) % TWO_PI - math.pi
    return float(np.max(np.abs(e)))


# ------------------------------------------------------------------------------------------------ OCP


_FUNCTIONS = {}


def interval_function(task, substeps):
    """``F(x, u, h, o) -> (x_end, g)``: ``substeps`` RK4 steps of ``h / substeps``; ``g`` stacks, per
    substep end, the two speeds and every link-circle clearance; ``o`` holds the circles (x, y, r)
    flat, so that one function serves every obstacle layout of a size (cached per arm and size)."""
    n = len(task.obstacles)
    key = (task.arm, n, substeps)
    if key not in _FUNCTIONS:
        x, u, h, o = ca.SX.sym("x", 4), ca.SX.sym("u", 2), ca.SX.sym("h"), ca.SX.sym("o", 3 * n)
        circles = [(o[3 * i], o[3 * i + 1], o[3 * i + 2]) for i in range(n)]
        xa, g = x, []
        for _ in range(substeps):
            xa = rk4(task.arm, xa, u, h / substeps)
            g += [xa[1], xa[3], *clearances(task.arm, xa, circles)]
        _FUNCTIONS[key] = ca.Function("F", [x, u, h, o], [xa, ca.vertcat(*g)])
    return _FUNCTIONS[key]


def _flat(obstacles):
    return np.array([v for o in obstacles for v in o], dtype=float).reshape(-1)


def representatives(task):
    """Every target ``target + 2 pi k`` (per joint) less than one turn from the start."""
    per_joint = []
    for x0, t in ((task.x0[0], task.target[0]), (task.x0[2], task.target[1])):
        k0 = math.floor((x0 - t) / TWO_PI)
        per_joint.append(sorted({t + TWO_PI * k for k in (k0 - 1, k0, k0 + 1, k0 + 2)
                                 if abs(t + TWO_PI * k - x0) < TWO_PI - 1e-9}))
    return list(itertools.product(*per_joint))


def speed_bound_intervals(task, rep):
    """A rigorous lower bound on M: each joint's angle distance at its speed limit."""
    lim = task.limits
    t = max(abs(rep[0] - task.x0[0]) / lim.omega_max[0], abs(rep[1] - task.x0[2]) / lim.omega_max[1])
    return max(1, math.ceil(t / lim.dt - 1e-9))


def interpolation_guess(task, goal, M):
    """States on the straight line in joint space from x0 to ``goal`` (4 entries), held inputs."""
    x0, goal = np.asarray(task.x0, float), np.asarray(goal, float)
    s = np.linspace(0.0, 1.0, M + 1)
    X = x0[:, None] + (goal - x0)[:, None] * s[None, :]
    T = M * task.limits.dt
    X[1, 1:-1] = (goal[0] - x0[0]) / T
    X[3, 1:-1] = (goal[2] - x0[2]) / T
    U = np.array([holding_input(task.arm, X[0, k], X[2, k]) for k in range(M)]).T
    umax = np.asarray(task.limits.u_max)[:, None]
    return X, np.clip(U, -umax, umax)


def resample(X, U, M):
    """A trajectory of any length on ``M`` intervals (normalised time; inputs by nearest interval)."""
    n = U.shape[1]
    s_old, s_new = np.linspace(0, 1, n + 1), np.linspace(0, 1, M + 1)
    Xn = np.array([np.interp(s_new, s_old, row) for row in X])
    idx = np.minimum((np.arange(M) + 0.5) / M * n, n - 1).astype(int)
    return Xn, U[:, idx]


def _ipopt(opti, max_iter):
    opti.solver("ipopt", {"expand": True, "print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes"},
                {"max_iter": max_iter, "tol": 1e-7, "constr_viol_tol": 1e-8, "mu_strategy": "adaptive"})


def _solve(opti, variables):
    started = time.perf_counter()
    try:
        sol = opti.solve()
        values, ok = [sol.value(v) for v in variables], True
    except RuntimeError:
        values, ok = [opti.debug.value(v) for v in variables], False
    stats = opti.stats()
    return ok, values, {"status": stats.get("return_status", "?"), "iterations": stats.get("iter_count", -1),
                        "seconds": time.perf_counter() - started}


def _path_constraints(opti, task, g, margin):
    n = 2 + 2 * len(task.obstacles)
    g = ca.reshape(g, n, -1)
    wmax = task.limits.omega_max
    opti.subject_to(opti.bounded(-wmax[0], g[0, :], wmax[0]))
    opti.subject_to(opti.bounded(-wmax[1], g[1, :], wmax[1]))
    if task.obstacles:
        opti.subject_to(ca.vec(g[2:, :]) >= margin)


_OCPS = {}


def _fixed_ocp(task, M, substeps, margin, terminal):
    """The OCP on ``M`` held intervals, built once per shape; x0 and the goal are parameters."""
    key = (task.arm, len(task.obstacles), task.limits, M, substeps, margin, terminal)
    if key in _OCPS:
        return _OCPS[key]
    lim = task.limits
    opti = ca.Opti()
    X, U = opti.variable(4, M + 1), opti.variable(2, M)
    x0, goal, obs = opti.parameter(4), opti.parameter(4), opti.parameter(3 * len(task.obstacles))
    F = interval_function(task, substeps).map(M)
    XN, G = F(X[:, :M], U, lim.dt, ca.repmat(obs, 1, M))
    opti.subject_to(X[:, 0] == x0)
    opti.subject_to(X[:, 1:] == XN)
    for i in range(2):
        opti.subject_to(opti.bounded(-lim.u_max[i], U[i, :], lim.u_max[i]))
    _path_constraints(opti, task, G, margin)
    xe = X[:, M]
    if terminal == "target":
        opti.subject_to(opti.bounded(-TERMINAL_TOL, xe - goal, TERMINAL_TOL))
    elif terminal == "rest":
        opti.subject_to(opti.bounded(-TERMINAL_TOL, xe[[1, 3]], TERMINAL_TOL))
        hold = holding_input(task.arm, xe[0], xe[2], ca)
        for i in range(2):
            opti.subject_to(opti.bounded(-lim.u_max[i], hold[i], lim.u_max[i]))
    umax = np.asarray(lim.u_max, float)
    opti.minimize(1e-3 * ca.sumsqr(U / umax[:, None]) / M)
    _OCPS[key] = (opti, X, U, x0, goal, obs)
    return _OCPS[key]


def solve_fixed(task, M, rep, guess, substeps, margin=NODE_MARGIN, max_iter=1000, terminal="target"):
    """The feasibility OCP on ``M`` held intervals. ``terminal``: ``"target"`` (at rest within
    TERMINAL_TOL of ``rep``), ``"rest"`` (at rest anywhere, holdable) or ``"none"``. Returns
    ``(ok, X, U, info)``."""
    opti, X, U, x0, goal, obs = _fixed_ocp(task, M, substeps, margin, terminal)
    opti.set_value(x0, np.asarray(task.x0, float))
    if task.obstacles:
        opti.set_value(obs, _flat(task.obstacles))
    opti.set_value(goal, np.array([rep[0], 0.0, rep[1], 0.0]) if rep else np.zeros(4))
    Xg, Ug = guess
    opti.set_initial(X, Xg)
    opti.set_initial(U, Ug)
    _ipopt(opti, max_iter)
    ok, (Xv, Uv), info = _solve(opti, [X, U])
    return ok, np.asarray(Xv).reshape(4, M + 1), np.asarray(Uv).reshape(2, M), info


#: the free-time OCP's substeps may be at most this long [s], so that no link hops over a circle
FREE_SUBSTEP_MAX = 0.025


def solve_free_time(task, rep, N=30, substeps=4, max_iter=1000):
    """The free-final-time OCP (N intervals of a free, equal length): an estimate of the time."""
    lim = task.limits
    opti = ca.Opti()
    X, U, T = opti.variable(4, N + 1), opti.variable(2, N), opti.variable()
    F = interval_function(task, substeps).map(N)
    XN, G = F(X[:, :N], U, ca.repmat(T / N, 1, N), ca.repmat(ca.DM(_flat(task.obstacles)), 1, N))
    opti.subject_to(X[:, 0] == np.asarray(task.x0, float))
    opti.subject_to(X[:, 1:] == XN)
    for i in range(2):
        opti.subject_to(opti.bounded(-lim.u_max[i], U[i, :], lim.u_max[i]))
    _path_constraints(opti, task, G, NODE_MARGIN)
    goal = np.array([rep[0], 0.0, rep[1], 0.0])
    opti.subject_to(opti.bounded(goal - TERMINAL_TOL, X[:, N], goal + TERMINAL_TOL))
    t_max = N * substeps * FREE_SUBSTEP_MAX
    opti.subject_to(opti.bounded(0.05, T, t_max))
    opti.minimize(T)
    T0 = min(max(speed_bound_intervals(task, rep) * lim.dt * 1.5, 1.0), t_max)
    Xg, Ug = interpolation_guess(task, goal, N)
    opti.set_initial(X, Xg)
    opti.set_initial(U, Ug)
    opti.set_initial(T, T0)
    _ipopt(opti, max_iter)
    ok, (Xv, Uv, Tv), info = _solve(opti, [X, U, T])
    ok = ok and float(Tv) < t_max - 1e-3
    return ok, np.asarray(Xv).reshape(4, N + 1), np.asarray(Uv).reshape(2, N), float(Tv), info


def accept(task, rep, X, U, substeps):
    """Dense check of a solution: the end within TERMINAL_TOL (a small allowance for the dense
    integrator), the clearance's lower bound >= 0 and the speeds within their limits."""
    sim = simulate(task, U.T)
    goal = np.array([rep[0], 0.0, rep[1], 0.0])
    end_error = float(np.max(np.abs(sim["x"][-1] - goal)))
    ok = (sim["clearance_lower_bound"] >= 0.0
          and all(w <= wm + OMEGA_TOL for w, wm in zip(sim["omega_max"], task.limits.omega_max)))
    return ok, {**sim, "end_error": end_error}


@dataclass
class Result:
    task: str
    M: int = -1
    time: float = math.nan
    representative: tuple = ()
    U: np.ndarray = None
    X: np.ndarray = None
    substeps: int = 0
    lower_bound_M: int = 0
    free_time_estimate: float = math.nan
    below: list = field(default_factory=list)
    log: list = field(default_factory=list)
    dense: dict = field(default_factory=dict)
    solve_seconds: float = 0.0

    def summary(self):
        return {"task": self.task, "M": self.M, "min_time": self.time, "representative": list(self.representative),
                "substeps": self.substeps, "speed_bound_M": self.lower_bound_M,
                "free_time_estimate": self.free_time_estimate, "M_minus_1": self.below,
                "M_minus_1_infeasible": bool(self.below) and not any(b.get("feasible") for b in self.below),
                "dense": {k: v for k, v in self.dense.items() if k != "x"}, "solve_seconds": self.solve_seconds,
                "inputs": None if self.U is None else self.U.T.tolist(), "log": self.log}


def min_time(task, substeps=5, max_M=60, verbose=False):
    """The minimum number of held intervals M* (and M* dt) from ``task.x0`` to rest at the target."""
    started = time.perf_counter()
    res = Result(task.name)
    say = (lambda *a: print(*a, file=sys.stderr, flush=True)) if verbose else (lambda *a: None)

    def fixed(M, rep, guess, s, max_iter=1000):
        ok, X, U, info = solve_fixed(task, M, rep, guess, s, max_iter=max_iter)
        good, dense = accept(task, rep, X, U, s) if ok else (False, {})
        res.log.append({"M": M, "rep": list(rep), "substeps": s, "dense_ok": good, **info})
        say(f"  M={M} rep={np.round(rep, 3).tolist()} S={s}: {info['status']} ({info['iterations']} it, "
            f"{info['seconds']:.1f} s){'' if good or not ok else ' dense check failed'}")
        return ok, good, X, U, dense

    def feasible(M, rep, tries, s):
        """The first guess that gives a solution the dense check accepts (doubling the substeps
        where the path between nodes fails it)."""
        for name, g in tries.items():
            ok, good, X, U, dense = fixed(M, rep, g, s)
            while ok and not good and s < 20:
                s *= 2
                ok, good, X, U, dense = fixed(M, rep, (X, U), s)
            tried[(M, tuple(rep), name)] = (res.log[-1]["status"], bool(ok and good))
            if ok and good:
                return (M, X, U, dense, s)
        return None

    tried = {}

    candidates = []
    for rep in representatives(task):
        ok, X, U, T, info = solve_free_time(task, rep)
        res.log.append({"free_time": T if ok else None, "rep": list(rep), **info})
        say(f"free time rep={np.round(rep, 3).tolist()}: {info['status']} T={T:.3f}")
        candidates.append({"T": T if ok else math.inf, "lb": speed_bound_intervals(task, rep), "rep": rep,
                           "free": (X, U) if ok else None})
    candidates.sort(key=lambda c: (c["T"], c["lb"]))
    # the free-time estimate orders the representatives; one without an estimate is scanned from
    # its speed bound only when no estimate exists at all
    scan = [c for c in candidates if math.isfinite(c["T"])] or candidates
    best = None
    for c in scan:
        rep, free, lb = c["rep"], c["free"], c["lb"]
        if best is not None and max(lb, math.floor(c["T"] / task.limits.dt)) >= best[0]:
            continue
        goal = [rep[0], 0.0, rep[1], 0.0]
        M = max(lb, math.ceil(c["T"] / task.limits.dt - 1e-6)) if free else lb
        found, s = None, substeps
        while M <= max_M and (best is None or M < best[0]):
            tries = {"optimum_compressed": resample(found[1], found[2], M)} if found else {}
            if free:
                tries["free_time"] = resample(*free, M)
            if found or not free:
                tries["interpolation"] = interpolation_guess(task, goal, M)
            hit = feasible(M, rep, tries, s)
            if hit is None:
                if found is not None:
                    break  # feasible at M + 1, not here
                M += 1
                continue
            found, s = hit, hit[4]
            if M <= lb:
                break
            M -= 1
        if found is not None and (best is None or found[0] < best[0]):
            best = (*found, rep, lb, c["T"])
    if best is None:
        res.solve_seconds = time.perf_counter() - started
        return res
    M, X, U, dense, s, rep, lb, T = best
    res.M, res.time, res.X, res.U, res.dense, res.representative = M, M * task.limits.dt, X, U, dense, rep
    res.substeps, res.lower_bound_M, res.free_time_estimate = s, lb, T
    # M* - 1 once more, for every representative the speed bound allows, with every guess at hand
    for c in candidates:
        if M - 1 < c["lb"]:
            res.below.append({"rep": list(c["rep"]), "verdict": "speed bound", "speed_bound_M": c["lb"]})
            continue
        goal = [c["rep"][0], 0.0, c["rep"][1], 0.0]
        tries = {"interpolation": interpolation_guess(task, goal, M - 1)}
        if c["free"]:
            tries["free_time"] = resample(*c["free"], M - 1)
        if tuple(c["rep"]) == tuple(rep):
            tries["optimum_compressed"] = resample(X, U, M - 1)
        for name, g in tries.items():
            key = (M - 1, tuple(c["rep"]), name)
            if key not in tried:
                ok, good, *_ = fixed(M - 1, c["rep"], g, s, max_iter=1500)
                tried[key] = (res.log[-1]["status"], bool(good))
            verdict, good = tried[key]
            res.below.append({"rep": list(c["rep"]), "guess": name, "verdict": verdict, "feasible": good})
    res.solve_seconds = time.perf_counter() - started
    return res


def solve_at(task, M, rep, substeps=5):
    """One feasibility OCP at ``M`` intervals for representative ``rep``, from the free-time
    estimate's trajectory (else the interpolation): ``(accepted, X, U, dense, info)``."""
    goal = [rep[0], 0.0, rep[1], 0.0]
    ok, Xf, Uf, _, _ = solve_free_time(task, rep)
    guess = resample(Xf, Uf, M) if ok else interpolation_guess(task, goal, M)
    ok, X, U, info = solve_fixed(task, M, rep, guess, substeps)
    good, dense = accept(task, rep, X, U, substeps) if ok else (False, {})
    return good, X, U, dense, info


def export_inputs(result, path):
    """The optimal held inputs as CSV (time, u1, u2), one row per interval, replayable on the plant."""
    dt = result.time / result.M
    lines = ["time,u1,u2"] + [f"{k * dt:.10g},{float(u[0])!r},{float(u[1])!r}" for k, u in enumerate(result.U.T)]
    Path(path).write_text("\n".join(lines) + "\n")


# ---------------------------------------------------------------------------------- avoidability


#: a plant clearance below this entered an obstacle (the threshold of scripts/campaign.py) [m]
PENETRATION = -1e-6
#: horizon of the avoidability OCP [s]: about twice the minimum time of the paper's half-turn swing
#: (1.6 s), room to brake and reach any clear holdable pose; a longer one could only add avoidable cases
AVOID_HORIZON = 3.0
#: horizon of the "stays clear at all" OCP that proves a collision inevitable [s]
CLEAR_HORIZON = 1.0


def _rest_goals(task):
    """Goal poses for the avoidability guesses: where it is, hanging down, and the target."""
    q1, q2 = task.x0[0], task.x0[2]

    def near(a, ref):
        return a + TWO_PI * round((ref - a) / TWO_PI)

    down = (near(-math.pi / 2, q1), near(-math.pi / 2, q2) if task.arm.convention == 0 else near(0.0, q2))
    return {"brake": (q1, q2), "hang": down,
            "target": (near(task.target[0], q1), near(task.target[1], q2)) if task.target else (q1, q2)}


def avoidable(x0, obstacles, arm=Arm(), limits=Limits(), target=None, horizon=AVOID_HORIZON,
              clear_horizon=CLEAR_HORIZON, substeps=5):
    """Whether some input sequence within ``limits`` keeps the whole arm clear of every obstacle from
    ``x0`` until it is at rest at a clear, holdable pose within ``horizon``.

    ``"avoidable"``: an OCP solution (rest at the end, |u_ss| <= u_max there, so it can stay) that the
    dense check accepts: a constructive answer. ``"inevitable"``: IPOPT finds even the weaker problem,
    staying clear for ``clear_horizon`` without coming to rest, infeasible from every guess (a
    numerical claim). ``"undetermined"`` otherwise. Returns ``(label, details)``.
    """
    task = Task("avoid", list(map(float, x0)), list(target) if target is not None else None,
                [tuple(map(float, o)) for o in obstacles], arm, limits)
    c0 = min(clearances(arm, np.asarray(task.x0), task.obstacles, np), default=math.inf)
    if c0 < 0.0:
        return "inevitable", {"reason": "start inside an obstacle", "start_clearance": c0}
    details = {"start_clearance": c0, "tries": []}
    goals = _rest_goals(task)

    def attempt(M, terminal):
        """The first accepted solution, else None and whether IPOPT solved any guess at all."""
        solved = False
        for name, q in goals.items():
            guess = interpolation_guess(task, [q[0], 0.0, q[1], 0.0], M)
            s = substeps
            while True:
                ok, X, U, info = solve_fixed(task, M, None, guess, s, terminal=terminal)
                good = False
                if ok:
                    sim = simulate(task, U.T)
                    good = sim["clearance_lower_bound"] >= 0.0 and all(
                        w <= wm + OMEGA_TOL for w, wm in zip(sim["omega_max"], limits.omega_max))
                details["tries"].append({"horizon": M * limits.dt, "terminal": terminal, "guess": name,
                                         "substeps": s, "status": info["status"], "accepted": good})
                solved |= ok
                if good:
                    return (X, U, sim), True
                if not ok or s >= 20:
                    break
                # solved at the nodes, refused between them: finer substeps from this solution
                s, guess = 2 * s, (X, U)
        return None, solved

    # the short, weaker problem first: infeasible from every guess means a collision within it
    found, solved = attempt(int(round(clear_horizon / limits.dt)), "none")
    if found is None:
        return ("undetermined" if solved else "inevitable"), details
    found, _ = attempt(int(round(horizon / limits.dt)), "rest")
    if found is None:
        return "undetermined", details
    X, U, sim = found
    details.update(rest=[float(X[0, -1]), float(X[2, -1])], dense_min_clearance=float(sim["min_clearance"]),
                   inputs=U.T.tolist())
    return "avoidable", details


def _campaign_rows(path):
    import pyarrow.parquet as pq

    path = Path(path)
    files = [path] if path.is_file() else (
        [path / "results.parquet"] if (path / "results.parquet").exists() else sorted((path / "parts").glob("*.parquet")))
    if not files:
        raise SystemExit(f"{path}: no results.parquet and no parts/*.parquet")
    rows = []
    for f in files:
        rows += pq.read_table(f).to_pylist()
    return rows


def _moves(row):
    """Does any obstacle of a campaign row move (a velocity or waypoints in ``p.motion``)?"""
    motion = json.loads(row.get("p.motion") or "[]")
    return any(any(v != 0 for v in m.get("velocity", (0, 0))) or m.get("waypoints") for m in motion)


def classify(path, horizon=AVOID_HORIZON, verbose=False, known=()):
    """Label every problem of a campaign result whose plant entered an obstacle (``min_clearance <
    PENETRATION``); one among moving obstacles is labelled ``moving`` (not classified). The arm and limits come from the campaign's base scenario (``campaign.json`` beside the
    results, else the built-in [common]). ``known``: entries of an earlier run, reused by id (a
    campaign still running can be classified part by part)."""
    known = {e["problem_id"]: e for e in known if e.get("horizon", horizon) == horizon}
    rows = _campaign_rows(path)
    base_dir = Path(path) if Path(path).is_dir() else Path(path).parent
    base = cosim.get_scenario(json.loads((base_dir / "campaign.json").read_text()).get("base")) \
        if (base_dir / "campaign.json").exists() else cosim.get_scenario()
    out = []
    for row in sorted(rows, key=lambda r: r["problem_id"]):
        if row.get("error") or not (row.get("min_clearance") is not None and row["min_clearance"] < PENETRATION):
            continue
        sc = {**base, "x0": json.loads(row["p.x0"]), "target": json.loads(row["p.target"]),
              "obstacles": json.loads(row["p.obstacles"]),
              "arm": {**base["arm"], "convention": int(row.get("p.arm.convention", base["arm"]["convention"]))}}
        if row["problem_id"] in known:
            out.append(known[row["problem_id"]])
            continue
        if _moves(row):
            # The offline OCP holds the circles at rest: its verdict would not be about this problem.
            out.append({"problem_id": row["problem_id"], "label": "moving", "min_clearance": row["min_clearance"]})
            continue
        task = task_from_scenario(sc, f"problem {row['problem_id']}")
        started = time.perf_counter()
        label, details = avoidable(task.x0, task.obstacles, task.arm, task.limits, task.target, horizon)
        entry = {"problem_id": row["problem_id"], "label": label, "min_clearance": row["min_clearance"],
                 "convention": task.arm.convention, "x0": task.x0, "target": task.target,
                 "obstacles": task.obstacles, "seconds": time.perf_counter() - started, "horizon": horizon,
                 **{k: v for k, v in details.items() if k != "inputs"}}
        out.append(entry)
        if verbose:
            print(f"problem {row['problem_id']:4d}: {label:12s} (plant {row['min_clearance']:+.3f} m, "
                  f"{entry['seconds']:.1f} s)", file=sys.stderr, flush=True)
    return {"problems": len(rows), "collisions": len(out),
            "counts": {k: sum(e["label"] == k for e in out)
                       for k in ("avoidable", "inevitable", "undetermined", "moving")},
            "horizon": horizon, "clear_horizon": CLEAR_HORIZON, "entries": out}


# ---------------------------------------------------------------------------------------------- CLI


def task_from_scenario(sc, name=None):
    """A Task from a scenario dict of cosim's reader (its convention, limits and dt)."""
    arm = Arm(**{k: float(sc["arm"][k]) for k in ("L1", "L2", "M1", "M2", "g")},
              convention=int(sc["arm"]["convention"]))
    c = sc["controller"]
    limits = Limits((float(c["u1_max"]), float(c["u2_max"])), (float(c["omega1_max"]), float(c["omega2_max"])),
                    float(c["dt"]))
    return Task(name or sc.get("name", "task"), [float(v) for v in sc["x0"]], [float(v) for v in sc["target"]],
                [tuple(map(float, o)) for o in sc["obstacles"]], arm, limits)


def load_tasks(path=TASKS):
    """Every task of a scenario-format file (``scripts/min_time_tasks.toml`` by default)."""
    scenarios, _ = cosim.load_scenarios(path)
    return [task_from_scenario(sc, name) for name, sc in scenarios.items()]


def _floats(text, n, what):
    try:
        v = [float(p) for p in text.split(",")]
    except ValueError:
        raise SystemExit(f"{what} must be {n} comma-separated numbers, was {text!r}") from None
    if len(v) != n or not all(math.isfinite(a) for a in v):
        raise SystemExit(f"{what} must be {n} finite comma-separated numbers, was {text!r}")
    return v


def table(results):
    lines = [f"{'task':20s} {'M*':>4s} {'min time [s]':>12s} {'M*-1':>16s} {'clearance [m]':>13s} {'solve [s]':>9s}"]
    for r in results:
        below = "infeasible" if r.below and not any(b.get("feasible") for b in r.below) else (
            "FEASIBLE" if r.below else "-")
        clr = r.dense.get("min_clearance", math.nan)
        lines.append(f"{r.task:20s} {r.M:4d} {r.time:12.1f} {below:>16s} {clr:13.3f} {r.solve_seconds:9.1f}")
    return "\n".join(lines)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["classify"]:
        ap = argparse.ArgumentParser(prog="min_time.py classify",
                                     description="Label a campaign's collisions as avoidable or inevitable.")
        ap.add_argument("result", help="campaign output directory (results.parquet or parts/) or a Parquet file")
        ap.add_argument("--horizon", type=float, default=AVOID_HORIZON, help="avoidability horizon [s]")
        ap.add_argument("--json-out", help="the labels as JSON (read back first: labelled problems are kept)")
        ap.add_argument("--follow", action="store_true",
                        help="a campaign still running: label its parts as they come, until results.parquet exists")
        a = ap.parse_args(argv[1:])
        known = json.loads(Path(a.json_out).read_text())["entries"] if a.json_out and Path(a.json_out).exists() else ()
        while True:
            done = (Path(a.result) / "results.parquet").exists() or not a.follow
            out = classify(a.result, a.horizon, verbose=True, known=known)
            known = out["entries"]
            if a.json_out:
                Path(a.json_out).write_text(json.dumps(out, indent=1, default=float))
            if done:
                break
            time.sleep(30)
        print(f"{out['problems']} problems, {out['collisions']} entered an obstacle: "
              + ", ".join(f"{v} {k}" for k, v in out["counts"].items()))
        return 0
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", help="a scenario of scripts/scenarios.toml (or of --scenarios)")
    ap.add_argument("--scenarios", help="scenario file for --scenario")
    ap.add_argument("--tasks", nargs="?", const=str(TASKS), help="every task of a file (default %(const)s)")
    ap.add_argument("--x0", help="theta1,omega1,theta2,omega2 (with --target)")
    ap.add_argument("--target", help="theta1,theta2")
    ap.add_argument("--obstacle", action="append", default=[], help="x,y,r (repeatable)")
    ap.add_argument("--convention", type=int, choices=(0, 1), default=0, help="with --x0: 0 absolute, 1 relative")
    ap.add_argument("--substeps", type=int, default=5, help="RK4 substeps per interval (doubled where needed)")
    ap.add_argument("--json-out", help="write the results (inputs included) as JSON")
    ap.add_argument("--inputs-out", help="with one task: write its optimal inputs as CSV")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args(argv)
    if a.tasks:
        tasks = load_tasks(a.tasks)
    elif a.x0 or a.target:
        if not (a.x0 and a.target):
            raise SystemExit("--x0 and --target go together")
        sc = cosim.get_scenario()
        sc = {**sc, "x0": _floats(a.x0, 4, "--x0"), "target": _floats(a.target, 2, "--target"),
              "obstacles": [_floats(o, 3, "--obstacle") for o in a.obstacle],
              "arm": {**sc["arm"], "convention": a.convention}}
        tasks = [task_from_scenario(sc, "explicit")]
    else:
        sc = cosim.get_scenario(a.scenario, a.scenarios or cosim.SCENARIOS)
        tasks = [task_from_scenario(sc)]
    results = []
    for t in tasks:
        r = min_time(t, substeps=a.substeps, verbose=a.verbose)
        results.append(r)
        print(f"{t.name}: M* = {r.M}, {r.time:.1f} s ({r.solve_seconds:.0f} s)", file=sys.stderr, flush=True)
    print(table(results))
    if a.json_out:
        Path(a.json_out).write_text(json.dumps([r.summary() for r in results], indent=1, default=float))
    if a.inputs_out:
        export_inputs(results[0], a.inputs_out)
    return 0 if all(r.M > 0 for r in results) else 1


if __name__ == "__main__":
    try:
        sys.exit(main())
    except cosim.ScenarioError as e:
        print(f"min_time.py: {e}", file=sys.stderr)
        sys.exit(2)
