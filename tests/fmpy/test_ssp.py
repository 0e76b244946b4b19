"""The SSP of the closed loop (scripts/ssp.py) run by both SSP importers, fmpy's ``simulate_ssp`` and
libcosim's SSP loader (libcosimpy): the file is valid and complete, each importer applies the
parameters bound in it, and both reach the Gauss-Seidel harness's outcome (fmpy on the default
scenario; libcosim, which cannot set Enumeration variables, on a task whose enumerations are the FMU's
start values). fmpy's zero connector start is survived by the controller's measurement check (status 4)."""

import math
import zipfile

import cosim
import numpy as np
import pytest
import ssp
from fmpy import read_model_description
from fmpy.ssp.ssd import read_ssd, read_ssv
from fmu_tools import fmu_path

#: exchanged and recorded columns compared between an importer and the scripted run
COMPARED = [n for n in cosim.DTYPE.names if n not in ("time", "solve_time", "kkt_residual")]


@pytest.fixture(scope="module")
def default_ssp(tmp_path_factory):
    return ssp.write_ssp(None, path=tmp_path_factory.mktemp("ssp") / "arm_nmpc_loop.ssp")


@pytest.fixture(scope="module")
def fmpy_run(default_ssp):
    return ssp.simulate(default_ssp)


#: a scenario on the FMU's default tuning: every Enumeration parameter at its start value
LIBCOSIM_SCENARIO = "task_above_right"


@pytest.fixture(scope="module")
def libcosim_ssp(tmp_path_factory):
    return ssp.write_ssp(LIBCOSIM_SCENARIO, path=tmp_path_factory.mktemp("ssp") / "task.ssp")


@pytest.fixture(scope="module")
def libcosim_run(libcosim_ssp):
    return ssp.simulate_libcosim(libcosim_ssp)


@pytest.fixture(scope="module")
def gauss_seidel():
    sc = cosim.get_scenario()
    return cosim.checks(cosim.simulate(sc), sc)


def test_ssp_holds_both_fmus_and_binds_parameters_per_component(default_ssp):
    with zipfile.ZipFile(default_ssp) as z:
        names = set(z.namelist())
    assert {"SystemStructure.ssd", *ssp.SSV.values(), "resources/arm_nmpc.fmu", "resources/two_link_arm.fmu"} <= names
    ssd = read_ssd(str(default_ssp))  # validates against the SSP 1.0 schema
    pairs = {(c.startElement, c.startConnector, c.endElement, c.endConnector) for c in ssd.system.connections}
    assert pairs == {("plant", n, "controller", n) for n in cosim.STATE} | {
        ("controller", n, "plant", n) for n in ("u1", "u2")
    }
    # libcosim reads no system-level binding: every parameter is bound at its component
    assert ssd.system.parameterBindings == []
    bound = {c.name: [b.source for b in c.parameterBindings] for c in ssd.system.elements}
    assert bound == {element: [source] for element, source in ssp.SSV.items()}


def test_parameter_sets_carry_the_scenario_for_a_jacobi_master(default_ssp):
    sc = cosim.get_scenario()
    values = {p.name: p.value for p in ssp.parameter_set(default_ssp).parameters}
    assert values["controller.delay_compensation"] is True
    assert values["controller.measurement_check"] is True
    assert int(values["controller.horizon"]) == sc["controller"]["horizon"]
    assert float(values["controller.q1"]) == sc["controller"]["q1"]
    assert float(values["plant.theta1_0"]) == sc["x0"][0]
    # the controller's inputs start at x0: its init-time solve and the first step's check use them
    assert [float(values[f"controller.{n}"]) for n in cosim.STATE] == sc["x0"]
    assert float(values["controller.obstacle_r"]) == float(values["plant.obstacle_r"]) == 0.4
    # inside the SSP the names are the FMUs' own
    raw = read_ssv(str(default_ssp), resource=ssp.SSV["controller"])
    assert raw.name == sc["name"] and "horizon" in {p.name for p in raw.parameters}


def test_a_scenarios_set_values_are_bound_in_the_ssp(tmp_path):
    sc = cosim.prepare(cosim.get_scenario(), cosim.parse_set(["two_link_arm.M2=1.2", "arm_nmpc.horizon=25"]))
    values = {p.name: p.value for p in ssp.parameter_set(ssp.write_ssp(sc, path=tmp_path / "set.ssp")).parameters}
    assert float(values["plant.M2"]) == 1.2 and float(values["controller.M2"]) == 1.0
    assert int(values["controller.horizon"]) == 25


def test_false_booleans_survive_fmpys_value_test(tmp_path):
    # fmpy sets a Boolean as `value != 0.0`; read_ssv gives the string "false", which would be true
    path = ssp.write_ssp("A_N5_unconstrained", path=tmp_path / "unconstrained.ssp")
    raw = {p.name: p.value for p in read_ssv(str(path), resource=ssp.SSV["controller"]).parameters}
    assert raw["state_constraints"] == "false" and (raw["state_constraints"] != 0.0)
    fixed = {p.name: p.value for p in ssp.parameter_set(path).parameters}
    assert fixed["controller.state_constraints"] is False and not (fixed["controller.state_constraints"] != 0.0)


def test_fmpy_run_reaches_the_gauss_seidel_outcome(fmpy_run, gauss_seidel):
    _, data, sc, _ = fmpy_run
    chk = cosim.checks(data, sc)
    assert cosim.mismatches(chk, sc) == []
    assert chk["converged"] and gauss_seidel["converged"]
    assert chk["min_clearance"] >= 0.0
    assert abs(chk["convergence_time"] - gauss_seidel["convergence_time"]) <= 0.5, (chk, gauss_seidel)
    assert chk["fallback_steps"] == 0


def test_fmpy_run_is_the_scripted_jacobi_run_with_zero_start(fmpy_run):
    raw, data, sc, _ = fmpy_run
    assert len(raw) == round(sc["stop_time"] / sc["controller"]["dt"])
    scripted = cosim.simulate(sc, ordering="jacobi", zero_start=True)
    assert scripted.delay_compensation is True
    ref = scripted.data[1:]  # fmpy has no row for the initial state
    assert data["time"] == pytest.approx(ref["time"], abs=1e-9)
    for name in COMPARED:
        diff = np.max(np.abs(data[name] - ref[name]))
        assert diff <= 1e-9, f"{name}: fmpy SSP vs scripted Jacobi differ by {diff}"


def test_fmpys_bogus_first_measurement_is_rejected_and_planned_around(fmpy_run):
    _, data, sc, logs = fmpy_run
    # over [0, dt) the plant held fmpy's u = 0: at the upright equilibrium it stays upright
    assert data["theta1"][0] == pytest.approx(math.pi / 2, abs=1e-9)
    # the first step saw (0, 0, 0, 0), rejected it (status 4), and planned from x0: a feasible plan
    assert data["status"][0] == ssp.STATUS_MEASUREMENT_REJECTED
    assert data["predicted_clearance"][0] > 0.0
    assert not np.any(data["status"][1:] == ssp.STATUS_MEASUREMENT_REJECTED)
    warnings = [m for s, c, m in logs["controller"] if s == "WARNING" and c == "logNmpcStatus"]
    first = warnings[0]
    assert first.startswith("t = 0.000 s: status 4 (measurement rejected"), warnings
    assert "theta1 = 0.000000 rad" in first and "expected 1.570796" in first and "bound" in first


def test_without_the_check_fmpys_zero_start_plans_from_inside_the_obstacle_and_brakes(tmp_path):
    # The zero measurement puts link 1 inside the paper's circle: every plan from it needs obstacle
    # slack, the SQP stops it as hopeless and the controller brakes instead of following it.
    path = ssp.write_ssp(None, path=tmp_path / "unchecked.ssp", measurement_check=False)
    _, data, sc, _ = ssp.simulate(path, stop_time=2.0)
    assert data["status"][0] == cosim.STATUS_INFEASIBLE
    assert np.min(data["clearance"]) >= 0.0


def test_libcosim_applies_every_parameter_of_the_ssp(libcosim_ssp, libcosim_run):
    _, _, applied = libcosim_run
    want = ssp.parameter_set(libcosim_ssp).parameters
    assert len(applied) >= 40
    inputs = {f"controller.{n}" for n in cosim.STATE}  # connected: they hold the last measurement
    variables = {e: {v.name: v for v in read_model_description(str(fmu_path(m))).modelVariables}
                 for e, m in ssp.COMPONENTS.items()}
    for p in want:
        element, name = p.name.split(".", 1)
        if p.name not in applied:
            # libcosim drops Enumeration variables: only those may be missing, at their start value
            var = variables[element][name]
            assert var.type == "Enumeration" and int(var.start) == int(p.value), p.name
            continue
        if p.name in inputs:
            continue
        if p.type == "Real":
            assert applied[p.name] == float(p.value), p.name
        elif p.type == "Integer":
            assert applied[p.name] == int(p.value), p.name
        else:
            assert applied[p.name] is p.value, p.name
    assert applied["controller.q1"] == 15.0 and applied["controller.delay_compensation"] is True


def test_libcosim_run_reaches_the_gauss_seidel_outcome(libcosim_run):
    data, sc, _ = libcosim_run
    gauss_seidel = cosim.checks(cosim.simulate(sc), sc)
    assert len(data) == round(sc["stop_time"] / sc["controller"]["dt"])
    chk = cosim.checks(data, sc)
    assert cosim.mismatches(chk, sc) == []
    assert chk["converged"] and chk["min_clearance"] >= 0.0
    assert abs(chk["convergence_time"] - gauss_seidel["convergence_time"]) <= 0.5, (chk, gauss_seidel)
    assert not np.any(data["status"] == ssp.STATUS_MEASUREMENT_REJECTED)


def test_libcosim_refuses_an_ssp_whose_enumerations_it_would_ignore(default_ssp, tmp_path):
    # the paper's default scenario names Euler and the paper's input cost, which are not the FMU's
    with pytest.raises(ValueError, match="controller.integrator = 0"):
        ssp.simulate_libcosim(default_ssp, stop_time=0.2)
    path = ssp.write_ssp("B_N15_eps0.1", path=tmp_path / "b.ssp")
    approach = read_model_description(str(fmu_path("arm_nmpc"))).modelVariables
    if next(v for v in approach if v.name == "approach").type != "Enumeration":
        # an Integer approach is applied: the scenario runs as bound
        _, _, applied = ssp.simulate_libcosim(path, stop_time=0.2)
        assert applied["controller.approach"] == 1
        return
    with pytest.raises(ValueError, match="controller.approach = 1"):
        ssp.simulate_libcosim(path, stop_time=0.2)


def test_libcosim_run_is_the_scripted_jacobi_run(libcosim_run):
    # libcosim propagates the connections during initialisation and exchanges after it
    data, sc, _ = libcosim_run
    ref = cosim.simulate(sc, ordering="jacobi").data[1:]
    assert data["time"] == pytest.approx(ref["time"], abs=1e-9)
    for name in COMPARED:
        diff = np.max(np.abs(data[name] - ref[name]))
        assert diff <= 1e-8, f"{name}: libcosim SSP vs scripted Jacobi differ by {diff}"
