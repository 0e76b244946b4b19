"""The physical limit of scripts/min_time.py, proven by the real plant FMU: its model against the
golden data, the optimal inputs replayed through two_link_arm.fmu (arrival, dense clearance, limits
from the plant's own outputs), M* - 1 refused, and the avoidability verdicts."""

import csv
import math

import numpy as np
import pytest

import cosim
import min_time as mt
from fmu_tools import ROOT, Slave

#: M* of scripts/min_time.py for these tasks (min_time_tasks.toml), and the representative it uses
EXPECTED = {
    "paper": (16, (3 * math.pi / 2, 3 * math.pi / 2)),
    "relative_paper": (18, (3 * math.pi / 2, 0.0)),
}


def _task(name):
    scenarios, _ = cosim.load_scenarios(mt.TASKS)
    return scenarios[name], mt.task_from_scenario(scenarios[name], name)


@pytest.mark.parametrize("case, convention", [("free_absolute", 0), ("forced_absolute", 0), ("free_relative", 1)])
def test_model_matches_golden_data(case, convention):
    """One 0.01 s step of the script's equations from every golden state lands on the next one."""
    with open(ROOT / "plant" / "shared" / "arm_model" / "tests" / "golden" / f"{case}.csv") as f:
        rows = [[float(v) for v in r] for r in list(csv.reader(f))[1:]]
    arm = mt.Arm(convention=convention)
    worst = 0.0
    for a, b in zip(rows, rows[1:]):
        x = np.array(a[1:5])
        for _ in range(10):
            x = mt.rk4(arm, x, np.array(a[5:7]), (b[0] - a[0]) / 10, np)
        worst = max(worst, float(np.max(np.abs(x - np.array(b[1:5])))))
    # RK4 at 1 ms leaves ~1e-8 at the fastest states; a wrong term leaves >= 1e-4
    assert worst < 1e-6, f"{case}: worst one-step difference {worst:.3e}"


def test_holding_input_holds_on_the_plant():
    """u_ss of the script keeps the plant at rest at a non-trivial holdable pose."""
    sc, task = _task("near_torque_limit")
    q1, q2 = task.target
    with Slave("two_link_arm") as plant:
        plant.initialize(**{**cosim.plant_parameters(sc), "theta1_0": q1, "theta2_0": q2})
        u = mt.holding_input(task.arm, q1, q2)
        plant.set(u1=u[0], u2=u[1])
        for k in range(10):
            plant.fmu.doStep(currentCommunicationPoint=k * 0.1, communicationStepSize=0.1)
        x = plant.get(*cosim.STATE)
    assert max(abs(x[0] - q1), abs(x[1]), abs(x[2] - q2), abs(x[3])) < 1e-9
    assert abs(u[0]) > 0.9 * task.limits.u_max[0]


def replay(sc, task, inputs):
    """The held inputs through the plant FMU: its state and dense clearance at every interval end."""
    dt = task.limits.dt
    xs, clearance = [], []
    with Slave("two_link_arm") as plant:
        plant.initialize(**cosim.plant_parameters(sc))
        xs.append(plant.get(*cosim.STATE))
        for k, u in enumerate(inputs):
            plant.set(u1=float(u[0]), u2=float(u[1]))
            plant.fmu.doStep(currentCommunicationPoint=k * dt, communicationStepSize=dt)
            xs.append(plant.get(*cosim.STATE))
            clearance.append(plant.get("clearance"))
    return np.array(xs), np.array(clearance)


@pytest.mark.parametrize("name", ["paper", "relative_paper"])
def test_minimum_time_replayed_on_the_plant(name, tmp_path):
    """The paper's task (1.6 s) and the same in the relative convention (1.8 s): M* intervals reach
    rest at the target on the real plant, the inputs replayed from the exported file; M* - 1 is
    refused."""
    sc, task = _task(name)
    M, rep = EXPECTED[name]
    good, X, U, dense, info = mt.solve_at(task, M, rep)
    assert good, f"M = {M}: {info['status']}, dense check {dense}"
    path = tmp_path / "inputs.csv"
    mt.export_inputs(mt.Result(name, M=M, time=M * task.limits.dt, U=U), path)
    with open(path) as f:
        rows = [[float(v) for v in r] for r in list(csv.reader(f))[1:]]
    assert [r[0] for r in rows] == pytest.approx([k * task.limits.dt for k in range(M)])
    inputs = np.array([r[1:] for r in rows])
    assert np.all(np.abs(inputs) <= np.array(task.limits.u_max) + 1e-9)
    xs, clearance = replay(sc, task, inputs)
    end = xs[-1]
    error = max(abs(end[0] - rep[0]), abs(end[1]), abs(end[2] - rep[1]), abs(end[3]))
    # the OCP's own tolerance plus the difference between its RK4 substeps and the plant's integrator
    assert error <= 2 * mt.TERMINAL_TOL, f"plant ends {error:.2e} from the target"
    assert mt.wrapped_error(task, end) <= 2 * mt.TERMINAL_TOL
    assert clearance.min() >= 0.0, f"plant clearance {clearance.min():.4f} m"
    assert np.max(np.abs(xs[:, [1, 3]])) <= max(task.limits.omega_max) + mt.OMEGA_TOL
    # M* - 1 intervals: IPOPT finds the same OCP infeasible from the optimum compressed in time
    ok, *_ = mt.solve_fixed(task, M - 1, rep, mt.resample(X, U, M - 1), 5)
    assert not ok


def test_avoidability_verdicts():
    """At rest and clear: avoidable; link 1 at 5 rad/s a few centimetres from the circle: inevitable."""
    obstacles = [(0.75, 0.0, 0.4)]
    label, details = mt.avoidable([math.pi / 2, 0.0, math.pi / 2, 0.0], obstacles)
    assert label == "avoidable", details
    # clearance 0.036 m, closing at up to 3.75 m/s: braking 5 rad/s needs far more than 0.06 rad
    x0 = [0.62, -5.0, 0.62, -5.0]
    assert 0.0 < min(mt.clearances(mt.Arm(), np.array(x0), obstacles, np)) < 0.05
    label, details = mt.avoidable(x0, obstacles)
    assert label == "inevitable", details


def test_classify_reads_a_campaign_result(tmp_path):
    """classify labels only the rows whose plant entered an obstacle, from the campaign's columns."""
    import json

    import pyarrow as pa
    import pyarrow.parquet as pq

    up = [math.pi / 2, 0.0, math.pi / 2, 0.0]
    rows = [
        # the plant stayed clear: not classified
        {"problem_id": 0, "error": "", "min_clearance": 0.2, "p.arm.convention": 0, "p.x0": json.dumps(up)},
        # the start itself is inside the circle: inevitable without an OCP
        {"problem_id": 1, "error": "", "min_clearance": -0.3, "p.arm.convention": 1, "p.x0": json.dumps(up)},
        # a failed run has no outcome to classify
        {"problem_id": 2, "error": "boom", "min_clearance": -0.1, "p.arm.convention": 0, "p.x0": json.dumps(up)},
        # among moving circles the offline OCP (circles at rest) has no verdict
        {"problem_id": 3, "error": "", "min_clearance": -0.1, "p.arm.convention": 0, "p.x0": json.dumps(up),
         "p.motion": json.dumps([{"obstacle": 1, "velocity": [0.1, 0.0]}])},
    ]
    for r, obstacle in zip(rows, ([0.75, 0.0, 0.4], [0.0, 0.5, 0.2], [0.75, 0.0, 0.4], [0.75, 0.0, 0.4])):
        r.update({"p.target": json.dumps([-math.pi / 2, 0.0]), "p.obstacles": json.dumps([obstacle])})
        r.setdefault("p.motion", "[]")
    (tmp_path / "parts").mkdir()
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "parts" / "part-000000.parquet")
    out = mt.classify(tmp_path)
    assert out["problems"] == 4 and out["collisions"] == 2
    assert out["counts"] == {"avoidable": 0, "inevitable": 1, "undetermined": 0, "moving": 1}
    entry, moving = out["entries"]
    assert moving == {"problem_id": 3, "label": "moving", "min_clearance": -0.1}
    assert entry["problem_id"] == 1 and entry["convention"] == 1 and entry["start_clearance"] < 0
