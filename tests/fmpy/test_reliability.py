"""Faults and model mismatch through the real FMUs (fmpy, Gauss-Seidel at 0.1 s, the paper's swing).

The plant FMU carries the mismatch (``M1``, ``M2``, ``damping1/2``, ``u1_saturation/u2_saturation``);
the controller FMU's measurement inputs carry seeded Gaussian noise. Whatever happens, the
controller must report valid outputs every step, and a plant collision deeper than 2 cm must come
with status 2/3 on that step, the one before or the one after (it said it could not keep clear).
"""

import math

import numpy as np
import pytest

from fmu_tools import STATE, Slave, gauss_seidel

Q15 = dict(q1=15.0, q3=15.0, horizon=20)
COLLISION_TOL = 0.02
NOISE = (0.01, 0.05)  # rad, rad/s


def faulty_loop(steps=100, plant=None, noise_seed=None, controller=None):
    """Run the coupled FMUs; return rows (theta1, omega1, theta2, omega2, clearance, status, u1, u2,
    cost, solve_time) per step."""
    noisy = None
    if noise_seed is not None:
        rng = np.random.default_rng(noise_seed)

        def noisy(x):
            return np.array(x) + rng.normal(0.0, [NOISE[0], NOISE[1], NOISE[0], NOISE[1]])

    with Slave("arm_nmpc") as c, Slave("two_link_arm") as p:
        c.initialize(**{**Q15, **(controller or {})})
        p.initialize(**(plant or {}))
        rows = [
            (*p.get(*STATE), p.get("clearance"), c.get("status"), *u, c.get("cost"), c.get("solve_time"))
            for u in gauss_seidel(c, p, steps, measure=noisy)
        ]
        return np.array(rows)


def unannounced_collisions(rows):
    """Steps whose plant clearance is below -COLLISION_TOL while status < 2 on it and both
    neighbours."""
    status = rows[:, 5]
    bad = []
    for k in np.flatnonzero(rows[:, 4] < -COLLISION_TOL):
        around = status[max(k - 1, 0) : k + 2]
        if np.all(around < 2):
            bad.append((int(k), float(rows[k, 4]), int(status[k])))
    return bad


def check_valid(rows):
    assert np.all(np.isin(rows[:, 5], [0, 1, 2, 3])), "status outside 0..3"
    assert np.all(np.isfinite(rows[:, 6:10])), "non-finite u, cost or solve_time"
    assert np.all(np.abs(rows[:, 6:8]) <= 10.0 + 1e-12), "command beyond u_max"


CASES = {
    "saturation 8 N m": dict(plant=dict(u1_saturation=8.0, u2_saturation=8.0)),
    "masses +20 %": dict(plant=dict(M1=1.2, M2=1.2)),
    "damping 0.5": dict(plant=dict(damping1=0.5, damping2=0.5)),
    "noise seed 1": dict(noise_seed=1),
    # Regression of bug C2 (node-only clearance constraints): with this noise the swing took link
    # 2 through the gap at omega2 = -4.8 rad/s; every node was clear (predicted 0.044 m at
    # t = 0.8 s) but between the nodes the plant cut 5.8 cm into the obstacle with status 0. The
    # swept-clearance rows (default) keep the path clear.
    "noise seed 2": dict(noise_seed=2),
    # Since the swing's indefinite Hessians are convexified without Gauss-Newton (ocp.rs,
    # `Curvature`), the node-only OCP announces seed 2's collision (status 2); with seed 9 it cuts
    # 3.6 cm into the obstacle at step 8 with status 0, while the swept rows keep it clear (0.005 m).
    "noise seed 9": dict(noise_seed=9),
    # The same run with the paper's node-only OCP shows the bug is real, and still announced as
    # fine: kept as a strict xfail so that the regression above keeps its meaning.
    "noise seed 9, node-only OCP": pytest.param(
        dict(noise_seed=9, controller=dict(swept_clearance=False, clearance_margin=0.0)),
        marks=pytest.mark.xfail(strict=True, reason="BUG C2 without swept_clearance: collision between nodes, status 0"),
    ),
    "all at once": dict(
        plant=dict(M1=1.2, M2=1.2, damping1=0.5, damping2=0.5, u1_saturation=8.0, u2_saturation=8.0),
        noise_seed=3,
    ),
    "approach B, saturation and noise": dict(
        plant=dict(u1_saturation=8.0, u2_saturation=8.0), noise_seed=4, controller=dict(approach=1)
    ),
}


@pytest.mark.parametrize("case", list(CASES.values()), ids=list(CASES))
def test_fault_keeps_clear_or_is_announced(case):
    rows = faulty_loop(**case)
    check_valid(rows)
    bad = unannounced_collisions(rows)
    assert not bad, f"collisions without status 2/3 (step, clearance, status): {bad}"


def test_saturated_plant_still_swings_down_clear():
    """8 N m of the 10 the controller plans with: the swing still ends near the bottom, clear."""
    rows = faulty_loop(steps=150, plant=dict(u1_saturation=8.0, u2_saturation=8.0))
    assert rows[:, 4].min() >= -COLLISION_TOL
    err = rows[-1, :4] - np.array([1.5 * math.pi, 0.0, 1.5 * math.pi, 0.0])
    err[[0, 2]] = (err[[0, 2]] + math.pi) % (2 * math.pi) - math.pi
    assert np.linalg.norm(err) < 0.5, f"final error {np.linalg.norm(err)}"
