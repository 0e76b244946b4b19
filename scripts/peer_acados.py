"""acados peer of arm_nmpc: the OCPs of ``peer_casadi.py`` solved by acados over HPIPM, in the same loop.

The OCP is ``peer_casadi``'s (same discrete dynamics F, costs, constraints, horizon, dt, equivalent
target, interpolation guess, shifted warm start and accurate plant), written in acados' form::

    stage k = 0..N-1:  0.5 |(x_k - x_ref, u_k)|^2_W,  W = 2 diag(Q, R)   (= e'Qe + u'Ru)
    terminal:          0.5 |x_N - x_ref|^2_We,       We = 2 Q
    x_{k+1} = F(x_k, u_k)  (DISCRETE),  x_0 = x_meas,  |u_k| <= u_max
    |omega_k| <= omega_max and d^2 - r^2 >= 0 at nodes 1..N;  approach B: |e_N|^2 <= eps

Solvers (``VARIANTS``): SQP with the exact Hessian (eigenvalues projected to >= 1e-4, acados'
``PROJECT``), SQP with Gauss-Newton, and SQP_RTI (one iteration a step; the cold first step iterates
to convergence, as ours does). The QP solver is HPIPM on the uncondensed OCP QP
(``PARTIAL_CONDENSING_HPIPM`` with cond_N = N); ``OPTIONS`` states tolerances and limits.

The acados wheel (``scripts/requirements-acados.txt``) is installed by ``scripts/venv.sh`` into
``.venv/acados`` apart from site-packages: it vendors a slimmed casadi built for CPython 3.12 under
the same package name as the full casadi of ``scripts/requirements.txt``. That directory is appended
to ``sys.path``, so ``import casadi`` stays the full one (acados_template only uses casadi's public
API to generate C code), and its shared libraries, which carry no rpath, are preloaded with
RTLD_GLOBAL so the generated solver library finds them by soname.

Example::

    setup = peer_casadi.build_ocp("A", N=20, q=(15, 0, 15, 0), r=(2, 1))
    solver = build_solver(setup, "sqp_exact", "target/acados")
    run = closed_loop(setup, solver, peer_casadi.default_x0(), stop_time=30.0)
"""

import ctypes
import math
import os
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np
import peer_casadi as pc

ROOT = Path(__file__).resolve().parent.parent
#: where scripts/venv.sh installs the wheel; ARM_NMPC_ACADOS_DIR overrides it
DEFAULT_SITE = ROOT / ".venv" / "acados"
DEFAULT_BUILD_DIR = ROOT / "target" / "acados"
# dependency order: each library's DT_NEEDED is already loaded when it is loaded
_LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so")

VARIANTS = {
    "sqp_exact": {"nlp_solver_type": "SQP", "hessian_approx": "EXACT", "regularize_method": "PROJECT"},
    "sqp_gn": {"nlp_solver_type": "SQP", "hessian_approx": "GAUSS_NEWTON"},
    "rti": {"nlp_solver_type": "SQP_RTI", "hessian_approx": "GAUSS_NEWTON"},
}
LABELS = {
    "sqp_exact": "acados SQP exact",
    "sqp_gn": "acados SQP GN",
    "rti": "acados RTI GN",
}
OPTIONS = {
    "qp_solver": "PARTIAL_CONDENSING_HPIPM",
    "hpipm_mode": "BALANCE",
    "globalization": "FIXED_STEP",
    "nlp_solver_max_iter": 100,
    "nlp_solver_tol_stat": 1e-6,
    "nlp_solver_tol_eq": 1e-6,
    "nlp_solver_tol_ineq": 1e-6,
    "nlp_solver_tol_comp": 1e-6,
    "qp_solver_iter_max": 100,
    "print_level": 0,
}
# The clearance rows d^2 - r^2 need no upper side; this one is never reached by a unit-scale arm.
_NO_UPPER = 1e4
# acados' return codes (acados/utils/types.h) mapped to arm_nmpc's status integer.
_ACADOS_STATUS = {0: pc.STATUS_SOLVED, 2: pc.STATUS_INEXACT, 3: pc.STATUS_INEXACT}
ACADOS_STATUS_NAMES = {0: "success", 1: "nan", 2: "max_iter", 3: "min_step", 4: "qp_failure", 5: "ready"}

_template = None


def acados_site():
    """Directory holding the installed ``acados`` package (the wheel's purelib)."""
    site = Path(os.environ.get("ARM_NMPC_ACADOS_DIR", DEFAULT_SITE))
    if not (site / "acados" / "__init__.py").is_file():
        raise FileNotFoundError(f"acados is not installed in {site}: run `source scripts/venv.sh`")
    return site


def load():
    """Set acados' environment, preload its libraries and return the ``acados_template`` module."""
    global _template
    if _template is not None:
        return _template
    site = acados_site()
    install = site / "acados" / "install"
    os.environ["ACADOS_SOURCE_DIR"] = str(install)
    os.environ["TERA_PATH"] = str(install / "bin" / "t_renderer")
    os.environ["ACADOS_PYTHON_INTERFACE_PATH"] = str(site / "acados" / "acados_template")
    for lib in _LIBS:
        ctypes.CDLL(str(install / "lib" / lib), mode=ctypes.RTLD_GLOBAL)
    if str(site) not in sys.path:
        sys.path.append(str(site))
    if Path(ca.__file__).resolve().is_relative_to(site.resolve()):
        raise RuntimeError(f"casadi was imported from the acados wheel ({ca.__file__}), not requirements.txt's")
    from acados import acados_template

    _template = acados_template
    return _template


def model_name(setup, variant):
    """A C identifier naming the generated solver: one per OCP and variant."""
    parts = [
        "arm",
        setup["approach"],
        str(setup["N"]),
        setup["integrator"],
        variant,
        "q" + "_".join(f"{v:g}".replace(".", "p") for v in setup["q"]),
    ]
    if setup["approach"] == "B":
        parts.append("eps" + f"{setup['eps']:g}".replace(".", "p").replace("-", "m"))
    if not setup["state_constraints"]:
        parts.append("free")
    return "_".join(parts)


def build_ocp(setup, variant):
    """The acados OCP object of a ``peer_casadi`` setup (not yet generated)."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {sorted(VARIANTS)}, was {variant!r}")
    if setup["convention"] != "absolute" or len(setup["obstacles"]) < 1:
        raise ValueError("the acados peer covers the absolute convention with at least one obstacle")
    at = load()
    N = setup["N"]
    x = ca.SX.sym("x", 4)
    u = ca.SX.sym("u", 2)
    x_ref = ca.SX.sym("x_ref", 4)
    model = at.AcadosModel()
    model.name = model_name(setup, variant)
    model.x, model.u, model.p = x, u, x_ref
    model.disc_dyn_expr = setup["step"](x, u)

    ocp = at.AcadosOcp()
    ocp.model = model
    ocp.dims.N = N
    ocp.parameter_values = np.array(setup["target"], dtype=float)
    ocp.cost.cost_type = "LINEAR_LS"
    ocp.cost.cost_type_e = "LINEAR_LS"
    ocp.cost.Vx = np.vstack([np.eye(4), np.zeros((2, 4))])
    ocp.cost.Vu = np.vstack([np.zeros((4, 2)), np.eye(2)])
    ocp.cost.W = 2.0 * np.diag(np.r_[setup["q"], setup["r"]])
    ocp.cost.yref = np.zeros(6)
    ocp.cost.Vx_e = np.eye(4)
    ocp.cost.W_e = 2.0 * np.diag(setup["q"])
    ocp.cost.yref_e = np.zeros(4)

    c = ocp.constraints
    c.x0 = pc.default_x0(setup["convention"])
    c.idxbu = np.array([0, 1])
    c.lbu, c.ubu = -setup["u_max"], setup["u_max"]
    h_e, lh_e, uh_e = [], [], []
    if setup["state_constraints"]:
        om = setup["omega_max"]
        c.idxbx = c.idxbx_e = np.array([1, 3])
        c.lbx = c.lbx_e = -om
        c.ubx = c.ubx_e = om
        h = pc.clearance_sq_sx(x, setup["obstacles"], setup["params"], setup["convention"])
        model.con_h_expr = h
        c.lh = np.zeros(h.shape[0])
        c.uh = np.full(h.shape[0], _NO_UPPER)
        h_e, lh_e, uh_e = [h], list(c.lh), list(c.uh)
    if setup["approach"] == "B":
        e = x - x_ref
        h_e.append(ca.dot(e, e))
        lh_e.append(-1.0)
        uh_e.append(setup["eps"])
    if h_e:
        model.con_h_expr_e = ca.vertcat(*h_e)
        c.lh_e, c.uh_e = np.array(lh_e), np.array(uh_e)

    o = ocp.solver_options
    # acados scales stage costs by the time step: with steps of 1 the objective is exactly J (the
    # discrete dynamics carry dt themselves).
    o.tf = float(N)
    o.integrator_type = "DISCRETE"
    o.qp_solver_cond_N = N
    for key, value in {**OPTIONS, **VARIANTS[variant]}.items():
        setattr(o, key, value)
    return ocp


def build_solver(setup, variant, build_dir=DEFAULT_BUILD_DIR):
    """Generate, compile (make + gcc, under build_dir) and load the acados solver of a setup."""
    at = load()
    ocp = build_ocp(setup, variant)
    out = Path(build_dir) / ocp.model.name
    out.mkdir(parents=True, exist_ok=True)
    ocp.code_export_directory = str(out / "c_generated_code")
    json_file = str(out / "acados_ocp.json")
    cwd = os.getcwd()
    os.chdir(out)  # acados_template writes some of its files into the working directory
    try:
        solver = at.AcadosOcpSolver(ocp, json_file=json_file, verbose=False)
    finally:
        os.chdir(cwd)
    # node 0 is the measurement: like peer_casadi, no clearance row there
    if setup["state_constraints"]:
        n_h = 2 * len(setup["obstacles"])
        solver.constraints_set(0, "lh", np.full(n_h, -_NO_UPPER))
    return {"solver": solver, "variant": variant, "ocp": ocp, "name": ocp.model.name}


def status_code(acados_status):
    """arm_nmpc's status integer for an acados return code."""
    return _ACADOS_STATUS.get(int(acados_status), pc.STATUS_FAILURE)


def _set_problem(setup, solver, x, x_ref):
    N = setup["N"]
    solver.set(0, "lbx", x)
    solver.set(0, "ubx", x)
    yref = np.r_[x_ref, 0.0, 0.0]
    for k in range(N):
        solver.set(k, "yref", yref)
        solver.set(k, "p", x_ref)
    solver.set(N, "yref", x_ref)
    solver.set(N, "p", x_ref)


def set_guess(setup, solver, xs, us):
    N = setup["N"]
    for k in range(N):
        solver.set(k, "x", xs[k])
        solver.set(k, "u", us[k])
    solver.set(N, "x", xs[N])


def get_plan(setup, solver):
    N = setup["N"]
    xs = np.array([solver.get(k, "x") for k in range(N + 1)])
    us = np.array([solver.get(k, "u") for k in range(N)])
    return xs, us


def _shift_duals(setup, solver):
    """Duals one stage forward where the stages' dimensions agree (the last repeated)."""
    N = setup["N"]
    pis = [solver.get(k, "pi") for k in range(N)]
    for k in range(N - 1):
        solver.set(k, "pi", pis[k + 1])
    lams = [solver.get(k, "lam") for k in range(1, N)]
    for k in range(1, N - 1):
        solver.set(k, "lam", lams[k])


def residuals(solver):
    """acados' KKT residuals (stationarity, equality, inequality, complementarity) of the iterate."""
    return np.asarray(solver.get_residuals(recompute=True), dtype=float)


def _converged(solver):
    tol = (
        OPTIONS["nlp_solver_tol_stat"],
        OPTIONS["nlp_solver_tol_eq"],
        OPTIONS["nlp_solver_tol_ineq"],
        OPTIONS["nlp_solver_tol_comp"],
    )
    return bool(np.all(residuals(solver) <= np.asarray(tol)))


def solve(built, setup, x, x_ref, cold=False):
    """One OCP solve from the iterate in the solver: (acados status, iterations, solve time [s]).

    RTI does one iteration; on a cold step it iterates (one RTI after another, which is a full-step SQP)
    until acados' residuals meet the tolerances or the iteration limit. Only the solver calls are timed.
    """
    solver = built["solver"]
    _set_problem(setup, solver, x, x_ref)
    if built["variant"] != "rti":
        t0 = time.perf_counter()
        status = solver.solve()
        return status, int(np.ravel(solver.get_stats("sqp_iter"))[0]), time.perf_counter() - t0
    elapsed, its = 0.0, 0
    while True:
        t0 = time.perf_counter()
        status = solver.solve()
        elapsed += time.perf_counter() - t0
        its += 1
        if not cold or status != 0 or its >= OPTIONS["nlp_solver_max_iter"] or _converged(solver):
            break
    if cold and status == 0 and not _converged(solver):
        status = 2
    return status, its, elapsed


def closed_loop(setup, built, x0, stop_time, record_plans=False):
    """The NMPC loop of ``peer_casadi.closed_loop`` with the acados solver (same plant, guess, shift).

    Steps hold t, x, u, status (0..3), acados_status, iterations, solve_time [s], cost (J at the
    returned iterate), clearance, target, and with record_plans plan_x and plan_u.
    """
    solver = built["solver"]
    dt, N = setup["dt"], setup["N"]
    x = np.asarray(x0, dtype=float).copy()
    xs, us = pc.interpolation_guess(setup, x)
    solver.reset()
    set_guess(setup, solver, xs, us)
    w = pc.pack(setup, xs, us)
    steps = []
    cold = True
    for k in range(int(round(stop_time / dt))):
        x_ref = pc.equivalent_target(setup["target"], w[6 * N : 6 * N + 4])
        status, its, solve_time = solve(built, setup, x, x_ref, cold)
        plan_x, plan_u = get_plan(setup, solver)
        finite = bool(np.all(np.isfinite(plan_x)) and np.all(np.isfinite(plan_u)))
        u0 = np.clip(plan_u[0], -setup["u_max"], setup["u_max"]) if finite else pc.braking_input(setup, x)
        x_next, clear = pc.plant_step(x, u0, dt, setup["params"], setup["convention"], setup["obstacles"])
        steps.append(
            {
                "t": k * dt,
                "x": x.tolist(),
                "u": u0.tolist(),
                "status": status_code(status) if finite else pc.STATUS_FAILURE,
                "acados_status": ACADOS_STATUS_NAMES.get(int(status), str(status)),
                "iterations": its,
                "solve_time": solve_time,
                "cost": float(solver.get_cost()) if finite else math.nan,
                "clearance": clear,
                "target": x_ref.tolist(),
            }
        )
        if record_plans:
            steps[-1]["plan_x"] = plan_x.tolist()
            steps[-1]["plan_u"] = plan_u.tolist()
        if finite:
            zeros = np.zeros(setup["n_w"]), np.zeros(setup["n_g"])
            w, _, _ = pc._shift(setup, pc.pack(setup, plan_x, plan_u), *zeros)
            _shift_duals(setup, solver)
            cold = False
        else:
            # a failed iterate is no start point: start again from the guess, like a first step
            solver.reset()
            w = pc.pack(setup, *pc.interpolation_guess(setup, x_next))
            cold = True
        sx, su = pc.unpack(setup, w)
        set_guess(setup, solver, sx, su)
        x = x_next
    return {"steps": steps, "x_final": x.tolist(), "t_final": len(steps) * dt}


def first_solve(setup, built):
    """The cold first step from the interpolation guess at the paper's start: (status, plan_x, plan_u)."""
    solver = built["solver"]
    x0 = pc.default_x0(setup["convention"])
    xs, us = pc.interpolation_guess(setup, x0)
    solver.reset()
    set_guess(setup, solver, xs, us)
    x_ref = pc.equivalent_target(setup["target"], xs[-1])
    status, _, _ = solve(built, setup, x0, x_ref, cold=True)
    return status, *get_plan(setup, solver)
