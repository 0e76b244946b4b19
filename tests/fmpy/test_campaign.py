"""Campaigns (scripts/campaign.py) on a local Dask cluster of two workers, through the real FMUs."""

import json
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

import campaign
import cosim
from fmu_tools import Slave

TIMING = set(campaign.TIMING)

GRID = """
[campaign]
title = "test grid"
source = "grid"
base = "A_N20_Q15"
stop_time = 2.0
batch = 2
[budget]
time_limit = 1000.0
max_iterations = 30
[grid]
"controller.horizon" = [8, 12]
"obstacles.0.2" = [0.3, 0.4]
"""

RANDOM = """
[campaign]
title = "test random"
source = "random"
base = "A_N20_Q15"
stop_time = 1.0
seed = 5
problems = 6
[budget]
time_limit = 1000.0
max_iterations = 30
[random]
"controller.horizon" = { integers = [8, 12] }
"x0.0" = { uniform = [-3.0, 3.0] }
"target.0" = { uniform = [-3.0, 3.0] }
"set.two_link_arm.M2" = { uniform = [0.9, 1.1] }
obstacles = { count = [1, 2], distance = [0.6, 1.8], radius = [0.1, 0.3] }
noise = { theta = 0.001, omega = 0.01 }
fault = { probability = 0.5, gain = [0.3, 0.9], time = [0.0, 1.0] }
[accept]
min_clearance = 0.05
"""

# The paper's failure case 1: without state constraints the arm goes through the obstacle; and a
# horizon the controller refuses (0), which must give an error row, not a lost campaign.
PENETRATING = """
[campaign]
title = "test penetrations"
source = "grid"
base = "A_N5_unconstrained"
stop_time = 4.0
[budget]
time_limit = 1000.0
max_iterations = 30
[grid]
"controller.horizon" = [5, 0, 8]
"""


def _file(tmp_path, text, name="c.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def _run(capsys, *argv):
    code = campaign.main([str(a) for a in argv])
    err = capsys.readouterr().err
    assert code == 0, err
    return err


def _rows(out):
    return pq.read_table(out / "results.parquet").to_pylist()


def _same(a, b, timing=False):
    """Rows equal (NaN equal to NaN), outside the load-dependent timing columns unless ``timing``."""
    assert [r["problem_id"] for r in a] == [r["problem_id"] for r in b]
    for ra, rb in zip(a, b):
        for key in set(ra) | set(rb):
            if key in TIMING and not timing:
                continue
            va, vb = ra.get(key), rb.get(key)
            if isinstance(va, float) and isinstance(vb, float) and math.isnan(va) and math.isnan(vb):
                continue
            assert va == vb, f"problem {ra['problem_id']}: {key} {va!r} != {vb!r}"


def test_loop_reused_across_runs_gives_the_rows_of_fresh_fmus():
    sc = cosim.get_scenario("A_N20_Q15")
    other = cosim.get_scenario("B_N15_eps0.1")
    fresh = cosim.simulate(sc, stop_time=2.0).data
    with cosim.Loop() as loop:
        cosim.simulate(other, stop_time=1.0, loop=loop)
        reused = cosim.simulate(sc, stop_time=2.0, loop=loop).data
        assert loop.runs == 2
    for name in fresh.dtype.names:
        if name != "solve_time":
            np.testing.assert_array_equal(fresh[name], reused[name], err_msg=name)


def test_scenario_set_overrides_reach_each_fmu():
    sc = cosim.get_scenario("A_N20_Q15")
    sc["set"] = {"two_link_arm": {"theta1_0": 1.0}, "arm_nmpc": {"horizon": 7}}
    res = cosim.simulate(sc, stop_time=0.2)
    assert res["theta1"][0] == 1.0
    base = cosim.simulate(cosim.get_scenario("A_N20_Q15"), stop_time=0.2)
    assert res["iterations"][0] != base["iterations"][0] or res["cost"][0] != base["cost"][0]


def test_grid_campaign_on_an_existing_cluster_writes_one_row_per_problem(tmp_path, capsys):
    from distributed import LocalCluster

    path = _file(tmp_path, GRID)
    out = tmp_path / "grid"
    # --scheduler: the client uploads the scripts and the FMUs to the cluster's workers.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        err = _run(capsys, path, "--out", out, "--scheduler", cluster.scheduler_address, "--no-report")
    rows = _rows(out)
    assert [r["problem_id"] for r in rows] == [0, 1, 2, 3]
    assert [(r["p.controller.horizon"], r["p.obstacles.0.2"]) for r in rows] == [(8, 0.3), (8, 0.4), (12, 0.3), (12, 0.4)]
    for r in rows:
        assert r["error"] == ""
        assert r["steps"] == 20 and sum(r[f"status_{s}"] for s in range(len(campaign.STATUS_NAMES))) == 20
        assert r["solve_time_max"] >= r["solve_time_median"] > 0
    # The row of problem 3 is what the harness measures on that scenario directly.
    c = campaign.load_campaign(path)
    (task,) = campaign.tasks(c, 0, [3])
    _, sc = campaign.build(c, task["base"], 0, 3)
    chk = cosim.checks(cosim.simulate(sc), sc)
    assert rows[3]["min_clearance"] == chk["min_clearance"] and rows[3]["cost"] == chk["cost"]
    assert rows[3]["converged"] == chk["converged"]
    assert "4 to run" in err and not list((out / "parts").iterdir())

    # A rerun with more problems runs only the new ones and keeps the old rows as they were.
    err = _run(capsys, path, "--out", out, "--workers", 2, "--problems", 4, "--no-report")
    assert "4 already in" in err and "0 to run" in err
    _same(_rows(out), rows, timing=True)

    # The same directory refuses the campaign with another seed.
    assert campaign.main([str(path), "--out", str(out), "--seed", "9", "--no-report"]) != 0
    assert "another campaign or seed" in capsys.readouterr().err


def test_rerun_skips_done_problems_and_a_killed_worker_loses_nothing(tmp_path, capsys):
    path = _file(tmp_path, RANDOM)
    first = tmp_path / "resumed"
    _run(capsys, path, "--out", first, "--workers", 2, "--problems", 3, "--no-report")
    before = _rows(first)
    err = _run(capsys, path, "--out", first, "--workers", 2, "--crash-on", 4, "--no-report")
    assert "3 already in" in err and "3 to run" in err
    after = _rows(first)
    _same(after[:3], before, timing=True)  # wall_time and worker included: not run again
    assert [r["problem_id"] for r in after] == list(range(6))
    assert (first / ".crash-4").exists()  # the worker running problem 4 did die
    assert all(r["error"] == "" for r in after)

    # One worker from scratch: the same rows (timing aside) whatever the number of workers.
    one = tmp_path / "one"
    _run(capsys, path, "--out", one, "--workers", 1, "--no-report")
    _same(_rows(one), after)
    faults = [r for r in after if r["p.fault.joint"]]
    assert faults and any(r["p.set.two_link_arm.M2"] != 1.0 for r in after)


def test_monte_carlo_campaign_runs_the_rust_problems_with_their_assertions(tmp_path, capsys):
    out = tmp_path / "mc"
    mc = campaign.ROOT / "scripts" / "campaigns" / "monte_carlo.toml"
    _run(capsys, mc, "--out", out, "--workers", 2, "--problems", 8)
    rows = _rows(out)
    rust = campaign.monte_carlo_problems(2024, 8)
    assert [r["problem_id"] for r in rows] == [p["id"] for p in rust] == list(range(8))
    for r, p in zip(rows, rust):
        assert r["error"] == "", r["error"]
        assert json.loads(r["p.x0"]) == p["x0"] and json.loads(r["p.obstacles"]) == p["obstacles"]
        assert r["p.controller.horizon"] == p["horizon"] and r["p.arm.convention"] == p["convention"]
        assert r["steps"] == 80
        assert (r["violations"], r["silent_collisions"], r["inexact_predicting_collision"]) == (0, 0, 0), r["findings"]
    assert {r["p.controller.approach"] for r in rows} == {0, 1}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["problems"] == 8 and summary["violations"] == 0


def test_step_assertions_catch_a_silent_collision():
    sc = cosim.get_scenario("A_N20_Q15")
    data = cosim.simulate(sc, stop_time=1.0).data.copy()
    assert campaign.step_assertions(data, sc) == ([], [], [])
    data["clearance"][4] = -0.01
    data["status"][2:4] = 0
    data["u1"][6] = 11.0
    violations, silent, _ = campaign.step_assertions(data, sc)
    assert silent and "step 3" in silent[0]
    assert violations and "step 6" in violations[0]


def test_report_lists_every_penetration_with_a_replay_command(tmp_path, capsys):
    path = _file(tmp_path, PENETRATING)
    out = tmp_path / "pen"
    _run(capsys, path, "--out", out, "--workers", 2)
    rows = _rows(out)
    assert "horizon must be >= 1, was 0" in rows[1]["error"]
    assert rows[0]["error"] == rows[2]["error"] == ""
    penetrating = [r["problem_id"] for r in rows if r["error"] == "" and r["min_clearance"] < -1e-6]
    assert penetrating, "the unconstrained arm went through the obstacle in no problem"
    page = (out / "report.html").read_text()
    assert "Loop errors (1)" in page
    assert f"Penetrations ({len(penetrating)})" in page
    for k in penetrating:
        assert f"--replay {k}</code>" in page
    for png in ("outcomes.png", "solver.png"):
        assert (out / png).stat().st_size > 10_000
    # The replay prints the same penetration.
    assert campaign.main([str(path), "--replay", str(penetrating[0])]) == 0
    text = capsys.readouterr().out
    assert f"{rows[penetrating[0]]['min_clearance']:+.3f}" in text and "penetration at t =" in text


def test_random_obstacle_speeds_move_the_obstacles_of_both_fmus():
    c = campaign.load_campaign(cosim.ROOT / "scripts" / "campaigns" / "moving_random.toml")
    base = campaign.base_scenario(c)
    params, sc = campaign.build(c, base, c["seed"], 0)
    assert [m["obstacle"] for m in params["motion"]] == list(range(1, len(params["obstacles"]) + 1))
    assert all(0.0 <= math.hypot(*m["velocity"]) <= 0.3 for m in params["motion"])
    assert params == campaign.build(c, base, c["seed"], 0)[0], "the same draw for the same problem"
    res = cosim.simulate(sc, stop_time=2.0)
    d = res.data
    x = np.column_stack([d[n] for n in cosim.STATE])
    circles = [[(*cosim.obstacle_at(sc, i, t), o[2]) for i, o in enumerate(sc["obstacles"])] for t in d["time"]]
    at_end = np.array([campaign.obstacle.clearance(x[k], circles[k])[0] for k in range(len(d))])
    # the plant's clearance is its minimum over the step ending at the row, to the moving circles
    assert np.all(d["clearance"][1:] <= at_end[1:] + 1e-9)
    assert json.loads(campaign._value(params["motion"])) == params["motion"]


def test_user_task_sampler_draws_holdable_clear_targets_reproducibly():
    c = campaign.load_campaign(cosim.ROOT / "scripts" / "campaigns" / "user_task.toml")
    base = campaign.base_scenario(c)
    # the FMU's defaults: the campaign sets nothing of the controller
    assert c["budget"] == {} and all(not k.startswith("controller.") for k in c["random"])
    problems = [campaign.build(c, base, c["seed"], k) for k in range(12)]
    assert [p for p, _ in problems] == [campaign.build(c, base, c["seed"], k)[0] for k in range(12)]
    assert problems[0][0] != campaign.build(c, base, c["seed"] + 1, 0)[0]
    counts, moving, resting = set(), 0, 0
    for params, sc in problems:
        u = campaign.holding_input(sc, sc["target"])
        assert abs(u[0]) <= 0.9 * sc["controller"]["u1_max"] and abs(u[1]) <= 0.9 * sc["controller"]["u2_max"]
        goal = [sc["target"][0], 0.0, sc["target"][1], 0.0]
        assert campaign.arm_clearance(sc, sc["x0"]) >= 0.1 and campaign.arm_clearance(sc, goal) >= 0.1
        assert campaign.path_exists(sc)
        counts.add(len(sc["obstacles"]))
        moving += len(sc["motion"])
        resting += len(sc["obstacles"]) - len(sc["motion"])
        assert all(0.05 <= math.hypot(*m["velocity"]) <= 0.3 for m in sc["motion"])
    assert counts == {1, 2, 3} and moving and resting
    # Holdable in the plant itself: at rest at the target under the computed input, it stays there.
    for _, sc in problems[:4]:
        u = campaign.holding_input(sc, sc["target"])
        with Slave("two_link_arm") as p:
            p.initialize(theta1_0=sc["target"][0], omega1_0=0.0, theta2_0=sc["target"][1], omega2_0=0.0)
            for k in range(20):
                p.set(u1=u[0], u2=u[1])
                p.fmu.doStep(currentCommunicationPoint=0.1 * k, communicationStepSize=0.1)
            x = p.get("theta1", "omega1", "theta2", "omega2")
        assert np.allclose(x, [sc["target"][0], 0.0, sc["target"][1], 0.0], atol=1e-6), (x, sc["target"])
    # the check refuses a target beyond the limits (link 1 horizontal needs 19.62 N m)
    assert not campaign.holdable(base, [0.0, -math.pi / 2], 0.9)
