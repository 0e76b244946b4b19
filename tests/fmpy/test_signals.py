"""Obstacles and the target as FMU inputs, through the real FMUs with fmpy: the plant moves an obstacle
at its velocity within the step and re-anchors it on a changed position, a NaN input is refused by
name, the harness's moving obstacle and target change reach both FMUs (the plant's own clearance
follows the scheduled motion, convergence is to the last target), and an SSP with a moving obstacle
runs through fmpy's SSP runner as the scripted Jacobi master does."""

import math

import cosim
import numpy as np
import obstacle
import pytest
import ssp
from fmpy.fmi1 import FMICallException
from fmu_tools import Slave

UP = [math.pi / 2, 0.0, math.pi / 2, 0.0]


def test_the_plant_moves_an_obstacle_at_its_velocity_and_re_anchors_it_on_a_new_position():
    with Slave("two_link_arm", logging_on=True) as p:
        p.initialize(obstacle_vx=-0.5)
        assert p.get("obstacle_x_now") == 0.75
        p.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=0.1)
        assert p.get("obstacle_x_now") == pytest.approx(0.70, abs=1e-12)
        # the arm stays straight up at rest: closest at the end of the step
        want = obstacle.clearance(UP, [(0.70, 0.0, 0.4)])[0]
        assert p.get("clearance") == pytest.approx(want, abs=1e-9)
        assert p.get("obstacle_x") == 0.75, "the input keeps the value set"
        p.set(obstacle_x=1.0)  # a changed position: re-anchored at t = 0.1
        p.fmu.doStep(currentCommunicationPoint=0.1, communicationStepSize=0.1)
        assert p.get("obstacle_x_now") == pytest.approx(0.95, abs=1e-12)
        with pytest.raises(FMICallException):
            p.set(obstacle2_vy=float("nan"))
        assert "obstacle2_vy must be finite, was NaN" in p.messages()
        p.fmu.doStep(currentCommunicationPoint=0.2, communicationStepSize=0.1)
        assert p.get("obstacle_x_now") == pytest.approx(0.90, abs=1e-12)


def test_the_controller_refuses_a_nan_target_by_name_and_keeps_the_last_one():
    with Slave("arm_nmpc", logging_on=True) as c:
        c.initialize(**dict(zip(cosim.STATE, UP)))
        with pytest.raises(FMICallException):
            c.set(target_theta1=float("nan"))
        assert "target_theta1 must not be NaN" in c.messages()
        assert c.get("target_theta1") == -math.pi / 2


@pytest.fixture(scope="module")
def moving():
    sc = cosim.get_scenario("task_moving_obstacle")
    return sc, cosim.simulate(sc)


def test_the_plants_clearance_follows_the_scheduled_motion(moving):
    sc, res = moving
    d = res.data
    x = np.column_stack([d[n] for n in cosim.STATE])
    moved = np.array([obstacle.clearance(x[k], [(*cosim.obstacle_at(sc, i, t), o[2]) for i, o in
                                                enumerate(sc["obstacles"])])[0] for k, t in enumerate(d["time"])])
    fixed = obstacle.clearance(x, [tuple(o) for o in sc["obstacles"]])
    # the plant's clearance is the minimum over the step ending at each row: at most the end's
    assert np.all(d["clearance"][1:] <= moved[1:] + 1e-9)
    # and close to it (within what the arm and the obstacle move in one step), unlike the fixed circle's
    assert np.max(np.abs(d["clearance"][1:] - moved[1:])) < 0.35
    assert np.max(np.abs(d["clearance"][1:] - fixed[1:])) > 0.05
    chk = cosim.checks(res, sc)
    assert chk["converged"] and chk["min_clearance"] >= 0.0, chk


def test_a_target_change_reaches_the_controller_and_convergence_is_to_the_last_target():
    sc = cosim.get_scenario("task_target_change")
    res = cosim.simulate(sc, stop_time=12.0)
    d = res.data
    first = dict(sc, targets=[sc["targets"][0]])
    before = d["time"] < 6.0 - 1e-9
    e_first = np.linalg.norm(cosim.errors(d, first), axis=1)
    e_last = np.linalg.norm(cosim.errors(d, sc), axis=1)
    # heading for the first target before the change, for the last one after it
    assert e_first[before][-1] < e_last[before][-1]
    assert e_last[-1] < e_first[-1]
    assert cosim.final_target(sc) == sc["targets"][-1][1:]
    assert cosim.events(sc, 0.1) == {60: {"arm_nmpc": {"target_theta1": -math.pi / 2, "target_theta2": -math.pi / 2}}}


def test_an_ssp_with_a_moving_obstacle_runs_through_fmpy_as_the_scripted_jacobi_master(tmp_path):
    path = ssp.write_ssp("task_obstacle_drift", path=tmp_path / "drift.ssp")
    values = {p.name: float(p.value) for p in ssp.parameter_set(path).parameters if p.type == "Real"}
    assert values["controller.obstacle_vx"] == values["plant.obstacle_vx"] == 0.03
    _, data, sc, _ = ssp.simulate(path, stop_time=6.0)
    ref = cosim.simulate(sc, stop_time=6.0, ordering="jacobi", zero_start=True).data[1:]
    data = data[: len(ref)]  # fmpy may add a last row at the stop time
    assert data["time"] == pytest.approx(ref["time"], abs=1e-9)
    for name in ("theta1", "omega1", "theta2", "omega2", "u1", "u2", "clearance"):
        assert np.max(np.abs(data[name] - ref[name])) <= 1e-9, name
    assert np.min(data["clearance"]) >= 0.0
    with pytest.raises(ValueError, match="cannot express"):
        ssp.write_ssp("task_moving_obstacle", path=tmp_path / "waypoints.ssp")
