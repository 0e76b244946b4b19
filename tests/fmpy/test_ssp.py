"""The SSP of the closed loop (scripts/ssp.py) run by fmpy.ssp.simulate_ssp: the file is valid and
complete, and fmpy's run is the scripted Jacobi run with fmpy's zero connector start, step for step."""

import math
import zipfile

import cosim
import numpy as np
import pytest
import ssp
from fmpy.ssp.ssd import read_ssd, read_ssv


@pytest.fixture(scope="module")
def default_ssp(tmp_path_factory):
    return ssp.write_ssp(None, path=tmp_path_factory.mktemp("ssp") / "arm_nmpc_loop.ssp")


@pytest.fixture(scope="module")
def fmpy_run(default_ssp):
    return ssp.simulate(default_ssp)


def test_ssp_holds_both_fmus_and_validates(default_ssp):
    with zipfile.ZipFile(default_ssp) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd", ssp.SSV, "resources/arm_nmpc.fmu", "resources/two_link_arm.fmu"} <= names
    ssd = read_ssd(str(default_ssp))  # validates against the SSP 1.0 schema
    pairs = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert pairs == {("plant", n, "controller", n) for n in cosim.STATE} | {
        ("controller", n, "plant", n) for n in ("u1", "u2")
    }
    assert ssd.system.parameterBindings[0].source == ssp.SSV


def test_parameter_set_carries_the_scenario_with_delay_compensation(default_ssp):
    sc = cosim.get_scenario()
    values = {p.name: p.value for p in ssp.parameter_set(default_ssp).parameters}
    assert values["controller.delay_compensation"] is True
    assert int(values["controller.horizon"]) == sc["controller"]["horizon"]
    assert float(values["controller.q1"]) == sc["controller"]["q1"]
    assert float(values["plant.theta1_0"]) == sc["x0"][0]
    # the controller's inputs start at x0 for its init-time solve
    assert float(values["controller.theta2"]) == sc["x0"][2]
    assert float(values["controller.obstacle_r"]) == float(values["plant.obstacle_r"]) == 0.4


def test_false_booleans_survive_fmpys_value_test(tmp_path):
    # fmpy sets a Boolean as `value != 0.0`; read_ssv gives the string "false", which would be true
    path = ssp.write_ssp("A_N5_unconstrained", path=tmp_path / "unconstrained.ssp")
    raw = {p.name: p.value for p in read_ssv(str(path), resource=ssp.SSV).parameters}
    assert raw["controller.state_constraints"] == "false" and (raw["controller.state_constraints"] != 0.0)
    fixed = {p.name: p.value for p in ssp.parameter_set(path).parameters}
    assert fixed["controller.state_constraints"] is False and not (fixed["controller.state_constraints"] != 0.0)


def test_fmpy_run_is_the_scripted_jacobi_run_with_zero_start(fmpy_run):
    raw, data, sc, _ = fmpy_run
    assert len(raw) == round(sc["stop_time"] / sc["controller"]["dt"])
    scripted = cosim.simulate(sc, ordering="jacobi", zero_start=True)
    assert scripted.delay_compensation is True
    ref = scripted.data[1:]  # fmpy has no row for the initial state
    assert data["time"] == pytest.approx(ref["time"], abs=1e-9)
    for name in cosim.DTYPE.names:
        if name in ("time", "solve_time"):  # solve_time is wall time
            continue
        diff = np.max(np.abs(data[name] - ref[name]))
        assert diff <= 1e-9, f"{name}: fmpy SSP vs scripted Jacobi differ by {diff}"


def test_fmpys_zero_start_feeds_the_plant_zero_and_the_controller_a_bogus_measurement(fmpy_run):
    _, data, sc, logs = fmpy_run
    natural = cosim.simulate(sc, stop_time=0.5, ordering="jacobi")
    # over [0, dt) the plant held u = 0: at the upright equilibrium it stays upright, while the
    # init-time command of a master that exchanges after initialisation moves it
    assert data["theta1"][0] == pytest.approx(math.pi / 2, abs=1e-9)
    assert abs(natural["theta1"][1] - math.pi / 2) > 1e-3
    # the first step's measurement 0 puts link 1 in the obstacle: that OCP is infeasible
    assert data["status"][0] == cosim.STATUS_INFEASIBLE
    assert natural["status"][1] != cosim.STATUS_INFEASIBLE
    assert any("t = 0.000 s: status 2" in m for _, _, m in logs["controller"]), logs["controller"][:3]
