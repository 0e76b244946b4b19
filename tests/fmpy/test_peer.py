"""Checks of the CasADi + IPOPT peer (scripts/peer_casadi.py) and of bench_peer.py's metrics: the
peer must solve the same OCP as ours, or the benchmark compares different problems."""

import json
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import bench_peer
import peer_casadi as pc


def _first_solve(setup):
    status, _, xs, us = pc.first_solve(setup)
    return status, (xs, us)


@pytest.mark.parametrize("convention", ["absolute", "relative"])
def test_lagrangian_model_matches_design_equations(convention):
    assert pc.model_mismatch(convention=convention) < 1e-10


def test_relative_and_absolute_models_agree_after_mapping():
    f_abs, _ = pc.lagrangian_model(convention="absolute")
    f_rel, _ = pc.lagrangian_model(convention="relative")
    x_rel = np.array([0.3, 1.2, -0.7, -0.4])
    tau = np.array([2.0, -1.5])
    x_abs = np.array([x_rel[0], x_rel[1], x_rel[0] + x_rel[2], x_rel[1] + x_rel[3]])
    a_abs = np.asarray(f_abs(x_abs, [tau[0] - tau[1], tau[1]])).ravel()
    a_rel = np.asarray(f_rel(x_rel, tau)).ravel()
    assert a_abs[1] == pytest.approx(a_rel[1], abs=1e-11)
    assert a_abs[3] == pytest.approx(a_rel[1] + a_rel[3], abs=1e-11)


def test_clearance_inside_on_outside():
    up = [math.pi / 2, 0, math.pi / 2, 0]
    # straight up: closest point of link 1 to (0.75, 0) is the origin, d = 0.75
    assert pc.clearance_np(up, pc.PAPER_OBSTACLES)[0] == pytest.approx(0.35, abs=1e-12)
    # link 1 along +x passes through the circle centre
    assert pc.clearance_np([0, 0, 0, 0], pc.PAPER_OBSTACLES)[0] == pytest.approx(-0.4, abs=1e-12)
    # link 1 tangent to the circle: sin(a) = 0.4 / 0.75
    a = math.asin(0.4 / 0.75)
    assert pc.clearance_np([a, 0, a, 0], pc.PAPER_OBSTACLES)[0] == pytest.approx(0.0, abs=1e-12)


def test_approach_a_solves_at_x0_and_plans_counter_clockwise():
    setup = pc.build_ocp("A", N=20)
    status, (xs, us) = _first_solve(setup)
    assert status == "Solve_Succeeded"
    assert xs[-1, 0] > xs[0, 0] + 1.0
    assert np.all(np.abs(us) <= 10.0 + 1e-6)


def test_approach_b_n10_eps001_infeasible_at_x0():
    setup = pc.build_ocp("B", N=10, eps=0.01)
    status, _ = _first_solve(setup)
    assert pc.status_code(status) == pc.STATUS_INFEASIBLE


def test_closed_loop_first_steps_turn_theta1_counter_clockwise():
    setup = pc.build_ocp("A", N=20)
    run = pc.closed_loop(setup, pc.default_x0(), stop_time=2.0)
    steps = run["steps"]
    assert len(steps) == 20
    assert all(s["status"] == pc.STATUS_SOLVED for s in steps)
    assert run["x_final"][0] > math.pi / 2 + 1.0
    assert min(s["clearance"] for s in steps) > 0.0
    # the first solve is cold, later ones reuse the shifted duals
    assert not steps[0]["warm_duals"] and steps[1]["warm_duals"]


def test_shift_moves_one_stage_and_appends_the_better_of_braking_and_holding():
    setup = pc.build_ocp("A", N=4)
    xs = np.arange(5 * 4, dtype=float).reshape(5, 4) * 0.1
    us = -np.arange(4 * 2, dtype=float).reshape(4, 2) - 1
    w = pc.pack(setup, xs, us)
    assert np.array_equal(np.vstack(pc.unpack(setup, w)[0]), xs)
    w2, _, _ = pc._shift(setup, w, w.copy(), np.zeros(setup["n_g"]))
    xs2, us2 = pc.unpack(setup, w2)
    assert np.array_equal(xs2[:4], xs[1:]) and np.array_equal(us2[:3], us[1:])
    # arm_nmpc's tail: holding torque minus 2 omega (clipped), or holding, whichever scores lower
    hold = np.clip(np.asarray(setup["gravity"](xs[4])).ravel(), -setup["u_max"], setup["u_max"])
    brake = np.clip(hold - 2.0 * xs[4][[1, 3]], -setup["u_max"], setup["u_max"])
    step = lambda u: np.asarray(setup["step"](xs[4], u)).ravel()  # noqa: E731
    x_ref = pc.equivalent_target(setup["target"], step(brake))
    scores = [pc._tail_score(setup, u, step(u), x_ref) for u in (brake, hold)]
    assert scores[0] != scores[1]
    chosen = (brake, hold)[int(scores[1] < scores[0])]
    assert np.allclose(us2[3], chosen) and not np.allclose(us2[3], us[3])
    assert np.allclose(xs2[4], step(chosen))


def test_tail_score_prices_a_speed_violation():
    setup = pc.build_ocp("A", N=4)
    x_ref = np.array(setup["target"], dtype=float)
    u = np.zeros(2)
    slow = x_ref + np.array([0.0, 1.0, 0.0, 0.0])
    fast = x_ref + np.array([0.0, setup["omega_max"][0] + 1.0, 0.0, 0.0])
    gap = pc._tail_score(setup, u, fast, x_ref) - pc._tail_score(setup, u, slow, x_ref)
    assert gap == pytest.approx(pc.SLACK_PENALTY, rel=1e-3)


def test_equivalent_target_and_wrap():
    t = pc.equivalent_target([-math.pi / 2, 0, -math.pi / 2, 0], [4.0, 0, -2.0, 0])
    assert t[0] == pytest.approx(3 * math.pi / 2) and t[2] == pytest.approx(-math.pi / 2)
    assert pc.wrap_angle(math.pi) == pytest.approx(math.pi)
    assert pc.wrap_angle(-math.pi) == pytest.approx(math.pi)


def _synthetic_steps(errors):
    target = pc.default_target()
    return [
        {
            "t": 0.1 * k,
            "x": (target + [e + 2 * math.pi, 0, e, 0]).tolist(),
            "u": [0.0, 0.0],
            "status": 0,
            "solve_time": 1e-3 * (k + 1),
            "iterations": 3,
            "cost": 0.0,
        }
        for k, e in enumerate(errors)
    ]


def test_summarize_convergence_time_uses_the_last_excursion():
    setup = pc.build_ocp("A", N=5)
    steps = _synthetic_steps([1.0, 0.01, 0.2, 0.01, 0.0])
    summary = pc.summarize(steps, setup, x_final=pc.default_target())
    assert summary["converged_at"] == pytest.approx(0.3)
    steps = _synthetic_steps([0.01, 0.01, 0.01, 0.3])
    summary = pc.summarize(steps, setup, x_final=pc.default_target() + [0.3, 0, 0, 0])
    assert summary["converged"] is False


def test_load_ours_names_the_missing_field():
    steps = _synthetic_steps([0.0, 0.0])
    del steps[1]["solve_time"]
    with pytest.raises(ValueError, match="step 1 lacks field 'solve_time'"):
        bench_peer.load_ours(json.dumps({"steps": steps}), "A20Q15", "test")
    with pytest.raises(ValueError, match="scenario must be 'A20Q15'"):
        bench_peer.load_ours(json.dumps({"scenario": "A30Q15", "steps": steps}), "A20Q15", "test")


def test_step_extremes_separate_the_cold_first_step_from_the_worst_warm_one():
    setup = pc.build_ocp("A", N=5)
    steps = _synthetic_steps([0.0, 0.0, 0.0, 0.0])
    for s, t in zip(steps, [9e-3, 1e-3, 4e-3, 2e-3]):
        s["solve_time"] = t
    summary = bench_peer.summarize(steps, setup)
    assert summary["solve_time_first"] == 9e-3
    assert summary["solve_time_max_warm"] == 4e-3
    assert summary["worst_warm_t"] == pytest.approx(steps[2]["t"])
    assert bench_peer.summarize(steps[:1], setup)["solve_time_max_warm"] is None


ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def nmpc_loop():
    """Our closed loop in Rust (src/bin/nmpc_loop.rs), as scripts/bench_peer.py runs it."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "nmpc_loop"], cwd=ROOT, check=True)
    return Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "nmpc_loop"


@pytest.mark.parametrize("name", ["A20Q15", "A30Q15"])
def test_closed_loop_has_the_ipopt_peers_outcome(nmpc_loop, name):
    """Issue 6's "same closed-loop outcome": both loops converge, at about the same time, clear of
    the obstacle, with closed-loop costs within 1 % (bench_peer's measure, on the peer's plant
    replay). At A N = 20 the Gauss-Newton first QP of each step once led ours to another local
    optimum of the OCP at t = 0.9 s (closed loop 6660 against IPOPT's 6465)."""
    out = subprocess.run(
        [str(nmpc_loop), "--scenario", name, "--stop-time", "30"], capture_output=True, text=True, check=True
    )
    steps = bench_peer.load_ours(out.stdout, name, "nmpc_loop")
    setup, _, peer = bench_peer.run_peer(name, 30.0)
    ours = pc.summarize(steps, setup)
    assert peer["converged"] and ours["converged"], (peer, ours)
    assert abs(ours["converged_at"] - peer["converged_at"]) <= 0.5, (peer["converged_at"], ours["converged_at"])
    assert min(ours["min_clearance"], peer["min_clearance"]) >= 0.0
    ratio = ours["closed_loop_cost"] / peer["closed_loop_cost"]
    assert abs(ratio - 1.0) <= 0.01, (ours["closed_loop_cost"], peer["closed_loop_cost"])
