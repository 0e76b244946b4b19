"""The controller FMU arm_nmpc, loaded through fmpy: validation, standalone simulation, refused bad
parameters / step sizes / measurements (with the variable named in the log), tunable changes, FMU state
bit for bit, independent instances, and the closed loop with the plant FMU."""

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu
from fmu_tools import STATE, Slave, fmu_path, gauss_seidel

Q15 = dict(q1=15.0, q3=15.0)
OUTPUTS = ("u1", "u2", "cost", "solve_time", "predicted_clearance", "terminal_error")


def test_validate_reports_no_problems():
    assert validate_fmu(str(fmu_path("arm_nmpc"))) == []


def test_simulate_fmu_standalone_with_a_constant_measurement():
    result = simulate_fmu(
        str(fmu_path("arm_nmpc")),
        stop_time=1.0,
        output_interval=0.1,
        start_values=Q15,
        output=["u1", "u2", "status", "iterations", "cost"],
    )
    assert len(result) == 11
    assert np.all(result["status"] == 0)
    # from straight up the plan starts the counter-clockwise swing: a positive shoulder torque
    assert np.all(result["u1"] > 0)
    assert np.all(np.abs(result["u1"]) <= 10 + 1e-9)


@pytest.mark.parametrize(
    "name, value",
    [
        ("horizon", 0),
        ("horizon", -3),
        ("approach", 3),
        ("integrator", 5),
        ("convention", -1),
        ("obstacle_count", 9),
        ("epsilon", -0.1),
        ("q1", -1.0),
        ("r2", 0.0),
        ("u1_max", float("nan")),
        ("omega2_max", -5.0),
        ("dt", 0.0),
        ("M2", -1.0),
        ("obstacle_r", 0.0),
        ("max_iterations", 0),
        ("qp_solver", 7),
    ],
)
def test_bad_parameter_is_refused_naming_the_variable(name, value):
    with Slave("arm_nmpc") as c:
        c.fmu.setupExperiment(startTime=0.0)
        try:
            c.set(**{name: value})  # NaN parameters are refused right here
        except FMICallException:
            assert name in c.messages(), c.messages()
            return
        c.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            c.fmu.exitInitializationMode()
        assert name in c.messages(), c.messages()


def test_riccati_qp_solver_alone_solves_approach_b():
    """The Riccati QP solver handles approach B's terminal cone: alone (qp_solver = 2) its first
    step from the top is solved (status 0) and brakes the same way as Clarabel's (qp_solver = 1)."""
    inputs = []
    for solver in (2, 1):
        with Slave("arm_nmpc") as c:
            c.initialize(approach=1, epsilon=0.01, qp_solver=solver, **Q15)
            c.set(theta1=math.pi / 2, omega1=0.0, theta2=math.pi / 2, omega2=0.0)
            c.fmu.doStep(0.0, 0.1)
            assert c.get("status") == 0, c.messages()
            inputs.append((c.get("u1"), c.get("u2")))
    assert max(abs(a - b) for a, b in zip(*inputs)) <= 1e-4, inputs


def test_bad_second_obstacle_is_named():
    with Slave("arm_nmpc") as c:
        c.fmu.setupExperiment(startTime=0.0)
        c.set(obstacle_count=2, obstacle2_x=0.0, obstacle2_y=1.5)
        # outside its declared range: refused at the set (an input), the value kept
        with pytest.raises(FMICallException):
            c.set(obstacle2_r=-0.2)
        assert "obstacle2_r must be in [0, 1000], was -0.2" in c.messages()
        # in range but 0 for an active obstacle: refused when initialisation ends
        c.set(obstacle2_r=0.0)
        c.fmu.enterInitializationMode()
        with pytest.raises(FMICallException):
            c.fmu.exitInitializationMode()
        assert "obstacle2_r must be finite and > 0, was 0" in c.messages()


def test_step_size_other_than_dt_is_refused():
    with Slave("arm_nmpc") as c:
        c.initialize(**Q15)
        with pytest.raises(FMICallException):
            c.fmu.doStep(0.0, 0.05)
        assert "dt" in c.messages() and "0.05" in c.messages()


def test_nan_measurement_is_refused_and_the_output_kept():
    with Slave("arm_nmpc") as c:
        c.initialize(**Q15)
        c.fmu.doStep(0.0, 0.1)
        before = c.get(*OUTPUTS)
        with pytest.raises(FMICallException):
            c.set(omega2=float("nan"))
        assert "omega2" in c.messages()
        with pytest.raises(FMICallException):
            c.set(theta1=float("inf"))
        assert "theta1" in c.messages()
        assert c.get(*OUTPUTS) == before


def test_fixed_parameter_refused_after_initialisation_tunable_accepted():
    with Slave("arm_nmpc") as c:
        c.initialize(**Q15)
        with pytest.raises(FMICallException):
            c.set(horizon=30)
        assert "horizon" in c.messages()
        c.set(q1=20.0, u1_max=8.0)  # tunable: takes effect at the next step
        c.fmu.doStep(0.0, 0.1)
        assert abs(c.get("u1")) <= 8.0 + 1e-9
        with pytest.raises(FMICallException):
            c.set(q1=-1.0)
        assert "q1" in c.messages()


def test_outputs_are_valid_right_after_initialisation_and_match_the_first_step():
    with Slave("arm_nmpc") as c:
        c.initialize(**Q15)
        at_init = c.get("u1", "u2", "cost", "status")
        c.fmu.doStep(0.0, 0.1)
        assert c.get("u1", "u2", "cost", "status") == at_init


def test_fmu_state_restores_bit_for_bit():
    with Slave("arm_nmpc") as c:
        c.initialize(**Q15)
        measurements = [(1.6 + 0.1 * k, 0.5, 1.6 + 0.08 * k, 0.4) for k in range(4)]
        c.set(**dict(zip(("theta1", "omega1", "theta2", "omega2"), measurements[0])))
        c.fmu.doStep(0.0, 0.1)
        state = c.fmu.getFMUstate()
        blob = c.fmu.serializeFMUstate(state)
        first = []
        for k, m in enumerate(measurements[1:], start=1):
            c.set(**dict(zip(("theta1", "omega1", "theta2", "omega2"), m)))
            c.fmu.doStep(0.1 * k, 0.1)
            first.append(c.get(*OUTPUTS))
        c.fmu.setFMUstate(state)
        again = []
        for k, m in enumerate(measurements[1:], start=1):
            c.set(**dict(zip(("theta1", "omega1", "theta2", "omega2"), m)))
            c.fmu.doStep(0.1 * k, 0.1)
            again.append(c.get(*OUTPUTS))
        c.fmu.freeFMUstate(state)
    # solve_time is wall time: compare the rest bit for bit
    strip = lambda rows: [r[:3] + r[4:] for r in rows]  # noqa: E731
    assert strip(first) == strip(again)
    with Slave("arm_nmpc") as d:
        d.initialize(**Q15)
        d.fmu.setFMUstate(d.fmu.deSerializeFMUstate(blob))
        fresh = []
        for k, m in enumerate(measurements[1:], start=1):
            d.set(**dict(zip(("theta1", "omega1", "theta2", "omega2"), m)))
            d.fmu.doStep(0.1 * k, 0.1)
            fresh.append(d.get(*OUTPUTS))
    assert strip(fresh) == strip(first)


def test_two_instances_with_different_settings_do_not_interfere():
    def run(c, steps=5):
        out = []
        for k in range(steps):
            c.fmu.doStep(0.1 * k, 0.1)
            out.append(c.get("u1", "u2", "cost"))
        return out

    with Slave("arm_nmpc", "alone") as c:
        c.initialize(**Q15)
        alone = run(c)
    with Slave("arm_nmpc", "a") as a, Slave("arm_nmpc", "b") as b:
        a.initialize(**Q15)
        b.initialize(horizon=10, approach=1, epsilon=0.5, u1_max=7.0)
        together = []
        for k in range(5):
            a.fmu.doStep(0.1 * k, 0.1)
            b.fmu.doStep(0.1 * k, 0.1)
            together.append(a.get("u1", "u2", "cost"))
            assert abs(b.get("u1")) <= 7.0 + 1e-9
    assert together == alone


def closed_loop(steps=300, **params):
    """Gauss-Seidel: controller first from the state at t, then the plant over [t, t + dt)."""
    with Slave("arm_nmpc") as c, Slave("two_link_arm") as p:
        c.initialize(**params)
        p.initialize()
        rows = [(*p.get(*STATE), p.get("clearance"), c.get("status")) for _ in gauss_seidel(c, p, steps)]
        return np.array(rows)


@pytest.mark.parametrize("qp_solver", [0, 1, 2])
def test_every_qp_solver_swings_the_arm_down(qp_solver):
    """Approach A, Q15, N = 20 with each QP backend (auto, Clarabel, Riccati): converged, clear."""
    rows = closed_loop(steps=250, **Q15, qp_solver=qp_solver)
    err = rows[-1, :4] - np.array([1.5 * math.pi, 0.0, 1.5 * math.pi, 0.0])
    err[[0, 2]] = (err[[0, 2]] + math.pi) % (2 * math.pi) - math.pi
    assert np.linalg.norm(err) < 0.05, f"final state {rows[-1, :4]}"
    assert rows[:, 4].min() >= 0.0, f"clearance {rows[:, 4].min()}"
    assert rows[-1, 5] == 0


def test_closed_loop_with_the_plant_converges_without_touching_the_obstacle():
    rows = closed_loop(**Q15)
    target = np.array([-math.pi / 2, 0.0, -math.pi / 2, 0.0])
    err = rows[:, :4] - target
    err[:, [0, 2]] = (err[:, [0, 2]] + math.pi) % (2 * math.pi) - math.pi
    dist = np.linalg.norm(err, axis=1)
    assert np.all(dist[-50:] < 0.05), f"not converged: final error {dist[-1]}"
    assert rows[:, 4].min() >= 0.0, f"collision: min clearance {rows[:, 4].min()}"
    assert rows[-1, 5] == 0
    # counter-clockwise: theta1 ends on the lift 3 pi / 2
    assert rows[-1, 0] == pytest.approx(1.5 * math.pi, abs=0.05)


def test_the_interior_point_budget_bounds_the_steps_iterations_by_count():
    import cosim

    def run(budget):
        sc = cosim.get_scenario("task_below_right")
        sc.setdefault("set", {}).setdefault("arm_nmpc", {})["max_qp_iterations"] = budget
        return cosim.simulate(sc, stop_time=1.0).data

    free, bounded, again = run(0), run(40), run(40)
    assert free["qp_iterations"].max() > 80, "the unbounded steps need more than the budget"
    # no QP starts once 40 are spent: the step ends within the budget plus its last QP
    assert np.all(bounded["qp_iterations"] <= free["qp_iterations"].max())
    capped = bounded["qp_iterations"] >= 40
    assert capped.any() and np.all(bounded["iterations"][capped] <= free["iterations"].max())
    assert bounded["qp_iterations"].sum() < free["qp_iterations"].sum()
    # the step that the budget cuts short reports it (status 1 or 2, not 0)
    first = int(np.argmax(free["qp_iterations"] > 40))
    assert bounded["status"][first] != 0
    for name in ("qp_iterations", "iterations", "status", "u1", "u2"):
        assert np.array_equal(bounded[name], again[name]), name
