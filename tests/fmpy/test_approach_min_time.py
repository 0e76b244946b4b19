"""Approach 2 (minimum time) through the real FMUs (Gauss-Seidel): on the default task it arrives
within 1.25 times the physical minimum time and stays, each step solved (status 0 or 1) and the
regulator (no SQP iterations) holding the target after arrival; a horizon bound too short for the
swing is reported as infeasible (status 2) in the outputs and the log, never hidden."""

import cosim
import numpy as np

SCENARIOS, _ = cosim.load_scenarios()
#: the physical limit of the default task (scripts/min_time.py: 16 intervals of dt = 0.1 s)
MIN_TIME = 1.6


def test_default_task_arrives_within_a_quarter_above_the_minimum_time_and_stays():
    sc = SCENARIOS["MT_N25"]
    assert sc["controller"]["approach"] == 2
    res = cosim.simulate(sc)
    chk = cosim.checks(res, sc)
    assert chk["converged"], cosim.table([(sc["name"], chk, [])])
    arrival = chk["convergence_time"]
    assert arrival <= 1.25 * MIN_TIME + 1e-9, f"arrived at {arrival} s, {arrival / MIN_TIME:.2f} x the limit"
    assert chk["min_clearance"] >= 0.0
    d = res.data
    assert set(np.unique(d["status"])) <= {0, 1}, np.unique(d["status"])
    held = d[d["time"] >= arrival + 0.5]
    assert len(held) > 50 and np.all(held["iterations"] == 0), "the regulator holds after arrival"
    assert np.all(np.abs(held["u1"]) < 0.5) and np.all(np.abs(held["u2"]) < 0.5)


def test_a_bound_too_short_for_the_swing_is_reported_infeasible():
    sc = dict(SCENARIOS["MT_N25"])
    sc["controller"] = dict(sc["controller"], horizon=3)
    res = cosim.simulate(sc, stop_time=0.5)
    d = res.data
    assert np.all(d["status"][:-1] == cosim.STATUS_INFEASIBLE), d["status"]
    first = [m for t, status, _, m in res.log if t == 0.0 and status == "WARNING"]
    assert first and "status 2" in first[0], res.log[:3]
    assert np.all(np.abs(d["u1"]) <= 10 + 1e-9) and np.all(np.abs(d["u2"]) <= 10 + 1e-9)


def test_the_decided_horizon_is_an_output_that_shrinks_along_the_motion():
    sc = SCENARIOS["MT_N25"]
    d = cosim.simulate(sc, stop_time=3.0).data
    n = d["horizon_used"]
    assert n[0] == sc["controller"]["horizon"], n[:3]
    moving = np.flatnonzero(n > 0)
    # one decision per step from the bound down to the regulator (0), never back up
    assert moving.size >= 10 and np.all(moving == np.arange(moving.size)), n
    assert np.all(np.diff(n[moving]) <= 0) and n[moving[-1]] <= 3, n
    assert np.sum(np.diff(n[moving]) < 0) >= moving.size - 3, n
    assert np.all(n[moving.size:] == 0) and np.all(d["iterations"][moving.size:] == 0), n
    # the plan's horizon in time ends near the arrival the closed loop reaches
    arrival = cosim.checks(cosim.simulate(sc), sc)["convergence_time"]
    assert abs(moving.size * sc["controller"]["dt"] - arrival) <= 0.2 + 1e-9, (moving.size, arrival)


def test_approaches_a_and_b_report_their_fixed_horizon():
    for name in ("A_N20_Q15", "B_N15_eps0.1"):
        sc = SCENARIOS[name]
        d = cosim.simulate(sc, stop_time=0.5).data
        assert np.all(d["horizon_used"] == sc["controller"]["horizon"]), (name, d["horizon_used"])


def test_the_real_time_table_reports_the_run_and_the_capped_work():
    import min_time_steps

    row = min_time_steps.measure("MT_N25")
    assert row["arrival"] <= 1.25 * MIN_TIME + 1e-9 and row["ratio"] == row["arrival"] / MIN_TIME
    # the per-step work is bounded by iteration counts (min_time.rs: COLD_ITERATIONS, STEP_ITERATIONS)
    assert 0 < row["max_iterations"] <= 20
    assert row["horizons"].startswith("25..") and row["clearance"] >= 0.0
    assert 0.0 < row["median_ms"] <= row["worst_ms"]
