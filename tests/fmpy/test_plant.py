"""The plant FMU two_link_arm, loaded through fmpy: validation, simulation, the golden reference,
dense clearance, start values of the binary against the XML, and refused bad input."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_tools import ROOT, Slave, fmu_path

GOLDEN = ROOT / "plant" / "shared" / "arm_model" / "tests" / "golden"


def run_plant(inputs, dt=0.1, **params):
    """Step the plant with a list of (u1, u2) held over dt; return the states, first one included."""
    with Slave("two_link_arm") as p:
        p.initialize(**params)
        states = [p.get("theta1", "omega1", "theta2", "omega2")]
        clearance = [p.get("clearance")]
        t = 0.0
        for u1, u2 in inputs:
            p.set(u1=u1, u2=u2)
            p.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=dt)
            t += dt
            states.append(p.get("theta1", "omega1", "theta2", "omega2"))
            clearance.append(p.get("clearance"))
        return np.array(states), np.array(clearance)


def test_validate_reports_no_problems():
    assert validate_fmu(str(fmu_path("two_link_arm"))) == []


def test_simulate_fmu_runs_30_s_free_swing_conserving_energy():
    result = simulate_fmu(
        str(fmu_path("two_link_arm")),
        stop_time=30.0,
        output_interval=0.1,
        start_values={"theta1_0": math.pi / 2 + 0.3, "theta2_0": math.pi / 2 - 0.2, "obstacle_count": 0},
        output=["theta1", "theta2", "energy", "tip_x", "tip_y"],
    )
    assert len(result) == 301
    assert result["time"][-1] == pytest.approx(30.0)
    energy = result["energy"]
    assert np.ptp(energy) < 1e-6, f"energy drift {np.ptp(energy)} J"
    # a free swing from near the top really moves
    assert np.ptp(result["theta1"]) > 1.0


@pytest.mark.parametrize("case", ["free_absolute", "forced_absolute", "free_relative"])
def test_matches_independent_sympy_scipy_reference(case):
    data = np.genfromtxt(GOLDEN / f"{case}.csv", delimiter=",", names=True)
    t = data["time"]
    # the golden files sample every 0.01 s; the plant is stepped at 0.1 s and compared there
    idx = np.flatnonzero(np.isclose(np.mod(t + 1e-9, 0.1), 0.0, atol=1e-6))
    x0 = [data[n][0] for n in ("theta1", "omega1", "theta2", "omega2")]
    inputs = [(data["u1"][i], data["u2"][i]) for i in idx[:-1]]
    states, _ = run_plant(
        inputs,
        theta1_0=x0[0],
        omega1_0=x0[1],
        theta2_0=x0[2],
        omega2_0=x0[3],
        convention=1 if case.endswith("relative") else 0,
        obstacle_count=0,
    )
    ref = np.column_stack([data[n][idx] for n in ("theta1", "omega1", "theta2", "omega2")])
    err = np.max(np.abs(states - ref))
    assert err < 1e-6, f"{case}: max state error {err}"


def test_clearance_catches_a_dip_between_communication_points():
    # Link 1 sweeps fast (about 5 rad/s) past a small obstacle that lies between two samples.
    x0 = dict(theta1_0=-0.6, omega1_0=10.0, theta2_0=-0.6, omega2_0=10.0, g=0.0)
    obstacle = dict(obstacle_x=0.5 * math.cos(-0.1), obstacle_y=0.5 * math.sin(-0.1), obstacle_r=0.03)
    states, clearance = run_plant([(0.0, 0.0)], dt=0.1, **x0, **obstacle)
    th_end = states[1, 0]
    assert -0.6 < -0.1 < th_end, "the link must pass the obstacle within the step"

    def point_clearance(theta):  # link 1 only matters: link 2 is collinear and further out
        c = np.array([obstacle["obstacle_x"], obstacle["obstacle_y"]])
        e = np.array([math.cos(theta), math.sin(theta)])
        s = np.clip(c @ e, 0.0, 1.0)
        return np.linalg.norm(s * e - c) - obstacle["obstacle_r"]

    assert point_clearance(-0.6) > 0 and point_clearance(th_end) > 0
    assert clearance[1] < 0, f"the dip inside the step was missed: clearance {clearance[1]}"
    assert clearance[1] == pytest.approx(-obstacle["obstacle_r"], abs=1e-3)


def test_start_values_of_the_binary_match_the_model_description():
    with Slave("two_link_arm") as p:
        # getters are legal from initialisation mode on (FMI 2.0 section 4.2.4)
        p.fmu.setupExperiment(startTime=0.0)
        p.fmu.enterInitializationMode()
        checked = 0
        for v in p.md.modelVariables:
            if v.causality in ("parameter", "input") and v.start is not None:
                value = p.get(v.name)
                expected = float(v.start) if v.type == "Real" else int(v.start)
                assert value == expected, f"{v.name}: binary {value} != XML {v.start}"
                checked += 1
        assert checked >= 40


def test_nan_input_is_refused_naming_the_variable():
    with Slave("two_link_arm") as p:
        p.initialize()
        with pytest.raises(FMICallException):
            p.set(u1=float("nan"))
        assert "u1" in p.messages()


def test_non_positive_mass_fails_initialisation_naming_the_variable():
    with Slave("two_link_arm") as p:
        p.fmu.setupExperiment(startTime=0.0)
        p.set(M1=-1.0)
        p.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            p.fmu.exitInitializationMode()
        assert "M1" in p.messages(), p.messages()


def test_fixed_parameter_cannot_change_after_initialisation():
    with Slave("two_link_arm") as p:
        p.initialize()
        with pytest.raises(FMICallException):
            p.set(L1=2.0)
        assert "L1" in p.messages()


def test_outputs_follow_the_kinematics():
    with Slave("two_link_arm") as p:
        p.initialize(theta1_0=0.3, theta2_0=-1.1, L1=0.8, L2=0.6)
        th1, th2 = p.get("theta1", "theta2")
        ex, ey, tx, ty = p.get("elbow_x", "elbow_y", "tip_x", "tip_y")
        assert (ex, ey) == pytest.approx((0.8 * math.cos(th1), 0.8 * math.sin(th1)), abs=1e-12)
        assert (tx, ty) == pytest.approx((ex + 0.6 * math.cos(th2), ey + 0.6 * math.sin(th2)), abs=1e-12)


def test_state_save_restore_reproduces_bit_for_bit():
    with Slave("two_link_arm") as p:
        p.initialize()
        p.set(u1=1.5, u2=-0.5)
        p.fmu.doStep(0.0, 0.1)
        state = p.fmu.getFMUstate()
        p.fmu.doStep(0.1, 0.1)
        first = p.get("theta1", "omega1", "theta2", "omega2", "clearance")
        p.fmu.setFMUstate(state)
        p.fmu.doStep(0.1, 0.1)
        again = p.get("theta1", "omega1", "theta2", "omega2", "clearance")
        p.fmu.freeFMUstate(state)
        assert first == again
        # serialized through bytes into a fresh instance, too
        blob = p.fmu.serializeFMUstate(p.fmu.getFMUstate())
    with Slave("two_link_arm") as q:
        q.initialize()
        q.fmu.setFMUstate(q.fmu.deSerializeFMUstate(blob))
        assert q.get("theta1", "omega1", "theta2", "omega2", "clearance") == again
