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
