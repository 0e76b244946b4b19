"""Independent golden reference trajectories of the two-link arm, for testing arm_model and the plant FMU.

The equations of motion are derived here with sympy from the Lagrangian of two point masses at the
link ends (paper eqs 1-7), separately for each angle convention, and integrated with scipy's DOP853
at rtol = atol = 1e-12. Nothing is shared with the Rust code.

Cases (paper parameters L1 = L2 = 1 m, M1 = M2 = 1 kg, g = 9.81, no damping; 5 s sampled every 0.01 s):
  free_absolute.csv    absolute convention, x0 = (pi/2 + 0.3, 0, pi/2 - 0.2, 0), u = 0
  forced_absolute.csv  absolute convention, x0 = (pi/2, 0, pi/2, 0), u held over 0.1 s intervals:
                       interval k = [0.1 k, 0.1 (k + 1)): u1 = 3 sin(0.7 k), u2 = 2 cos(1.3 k)
  free_relative.csv    relative convention, the same physical start as free_absolute:
                       x0 = (pi/2 + 0.3, 0, -0.5, 0), u = 0

CSV format (stable; the plant FMU test reads it too): header `time,theta1,omega1,theta2,omega2,u1,u2`,
floats written with repr (round-trip exact). u1, u2 on a row are the input held from that row's time
on, i.e. the value for interval k = row // 10 (on the last row, t = 5, that is k = 50, never applied).

Run: `source scripts/venv.sh && $PY scripts/golden_reference.py`.
"""

import csv
import math
import os

import numpy as np
import sympy as sp
from scipy.integrate import solve_ivp

PARAMS = {"L1": 1.0, "L2": 1.0, "M1": 1.0, "M2": 1.0, "g": 9.81}
T_END = 5.0
SAMPLE = 0.01
COMM_STEP = 0.1
SAMPLES_PER_STEP = 10
N_SAMPLES = 500
TOL = 1e-12
HEADER = ["time", "theta1", "omega1", "theta2", "omega2", "u1", "u2"]
OUT_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "plant", "shared", "arm_model", "tests", "golden")


def derive(convention):
    """Equations of motion M(q) qdd = u - h(q, qd) from the Lagrangian, as numeric callables.

    Returns (rhs, energy): rhs(t, x, u) -> xdot for x = [th1, w1, th2, w2]; energy(x) -> J.
    """
    t = sp.symbols("t")
    l1, l2, m1, m2, g = sp.symbols("L1 L2 M1 M2 g", positive=True)
    u1, u2 = sp.symbols("u1 u2")
    th1 = sp.Function("th1")(t)
    th2 = sp.Function("th2")(t)
    elbow = sp.Matrix([l1 * sp.cos(th1), l1 * sp.sin(th1)])
    if convention == "absolute":
        link2 = th2
    elif convention == "relative":
        link2 = th1 + th2
    else:
        raise ValueError(f"convention must be 'absolute' or 'relative', was {convention!r}")
    tip = elbow + sp.Matrix([l2 * sp.cos(link2), l2 * sp.sin(link2)])
    v_elbow = elbow.diff(t)
    v_tip = tip.diff(t)
    kinetic = sp.Rational(1, 2) * m1 * v_elbow.dot(v_elbow) + sp.Rational(1, 2) * m2 * v_tip.dot(v_tip)
    potential = m1 * g * elbow[1] + m2 * g * tip[1]
    lagrangian = kinetic - potential

    q = [th1, th2]
    forces = [u1, u2]
    eqs = [
        sp.expand(sp.diff(lagrangian.diff(qi.diff(t)), t) - lagrangian.diff(qi) - fi)
        for qi, fi in zip(q, forces)
    ]

    # Plain symbols for lambdify: angles, rates, accelerations.
    q1, w1, q2, w2, a1, a2 = sp.symbols("q1 w1 q2 w2 a1 a2")
    subs = {
        th1.diff(t, 2): a1,
        th2.diff(t, 2): a2,
    }
    subs_rates = {th1.diff(t): w1, th2.diff(t): w2}
    subs_angles = {th1: q1, th2: q2}

    def plain(expr):
        return expr.subs(subs).subs(subs_rates).subs(subs_angles)

    eqs = [plain(e) for e in eqs]
    mass, rest = sp.linear_eq_to_matrix(eqs, [a1, a2])
    # linear_eq_to_matrix gives mass * a = rest, i.e. rest = u - h
    mass = sp.simplify(mass)
    rest = sp.simplify(rest)
    energy = sp.simplify(plain(kinetic + potential))

    par = [l1, l2, m1, m2, g]
    mass_f = sp.lambdify([q1, w1, q2, w2, *par], mass, "numpy")
    rest_f = sp.lambdify([q1, w1, q2, w2, u1, u2, *par], rest, "numpy")
    energy_f = sp.lambdify([q1, w1, q2, w2, *par], energy, "numpy")
    pv = [PARAMS[k] for k in ("L1", "L2", "M1", "M2", "g")]

    def rhs(_t, x, u):
        m = np.array(mass_f(x[0], x[1], x[2], x[3], *pv), dtype=float)
        r = np.array(rest_f(x[0], x[1], x[2], x[3], u[0], u[1], *pv), dtype=float).reshape(2)
        acc = np.linalg.solve(m, r)
        return [x[1], acc[0], x[3], acc[1]]

    def energy_of(x):
        return float(energy_f(x[0], x[1], x[2], x[3], *pv))

    return rhs, energy_of


def forced_input(k):
    """Input held over communication interval k (zero-order hold)."""
    return (3.0 * math.sin(0.7 * k), 2.0 * math.cos(1.3 * k))


def simulate(rhs, x0, input_of_interval):
    """Integrate interval by interval (0.1 s, input held), sampling every 0.01 s.

    Returns a list of rows [time, th1, w1, th2, w2, u1, u2] for t = 0, 0.01, ..., 5.
    """
    rows = []
    x = np.array(x0, dtype=float)
    n_steps = N_SAMPLES // SAMPLES_PER_STEP
    for k in range(n_steps):
        u = input_of_interval(k)
        i0 = k * SAMPLES_PER_STEP
        times = [i / 100 for i in range(i0, i0 + SAMPLES_PER_STEP + 1)]
        sol = solve_ivp(
            rhs,
            (times[0], times[-1]),
            x,
            method="DOP853",
            t_eval=times,
            rtol=TOL,
            atol=TOL,
            args=(u,),
        )
        if not sol.success:
            raise RuntimeError(f"solve_ivp failed on interval {k}: {sol.message}")
        for j in range(SAMPLES_PER_STEP):
            rows.append([times[j], *sol.y[:, j], *u])
        x = sol.y[:, -1]
    rows.append([N_SAMPLES / 100, *x, *input_of_interval(n_steps)])
    return rows


def free_input(_k):
    return (0.0, 0.0)


def write_csv(path, rows):
    with open(path, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(HEADER)
        for r in rows:
            w.writerow([repr(float(v)) for v in r])


def generate(out_dir=OUT_DIR):
    """Build all three cases, write the CSVs, return a dict of diagnostics."""
    rhs_abs, energy_abs = derive("absolute")
    rhs_rel, energy_rel = derive("relative")
    x0_free = [math.pi / 2 + 0.3, 0.0, math.pi / 2 - 0.2, 0.0]
    x0_rel = [x0_free[0], 0.0, x0_free[2] - x0_free[0], 0.0]
    free_abs = simulate(rhs_abs, x0_free, free_input)
    forced_abs = simulate(rhs_abs, [math.pi / 2, 0.0, math.pi / 2, 0.0], forced_input)
    free_rel = simulate(rhs_rel, x0_rel, free_input)

    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, "free_absolute.csv"), free_abs)
    write_csv(os.path.join(out_dir, "forced_absolute.csv"), forced_abs)
    write_csv(os.path.join(out_dir, "free_relative.csv"), free_rel)

    e0 = energy_abs(free_abs[0][1:5])
    drift_abs = max(abs(energy_abs(r[1:5]) - e0) for r in free_abs)
    e0r = energy_rel(free_rel[0][1:5])
    drift_rel = max(abs(energy_rel(r[1:5]) - e0r) for r in free_rel)
    # The two conventions were derived separately: the same physical motion is a cross-check.
    mapped = max(
        max(
            abs(a[1] - r[1]),
            abs(a[2] - r[2]),
            abs(a[3] - (r[1] + r[3])),
            abs(a[4] - (r[2] + r[4])),
        )
        for a, r in zip(free_abs, free_rel)
    )
    return {
        "energy_drift_free_absolute": drift_abs,
        "energy_drift_free_relative": drift_rel,
        "absolute_vs_relative_max_state_diff": mapped,
        "energy_free_absolute": e0,
    }


if __name__ == "__main__":
    d = generate()
    print(f"free_absolute: E0 = {d['energy_free_absolute']:.12f} J, "
          f"max energy drift = {d['energy_drift_free_absolute']:.3e} J")
    print(f"free_relative: max energy drift = {d['energy_drift_free_relative']:.3e} J")
    print(f"free_absolute vs free_relative (mapped) max state difference = "
          f"{d['absolute_vs_relative_max_state_diff']:.3e}")
