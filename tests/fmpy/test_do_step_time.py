"""fmi2DoStep's currentCommunicationPoint must be the FMU's time (FMI 2.0 section 4.2.2): both FMUs
refuse a gap, an overlap and a repeated point with fmi2Error and a log line naming the expected and
the given time, accept masters that compute t = k*dt or t += dt, and start a new sequence after
fmi2Reset or fmi2SetFMUstate."""

import math

import pytest
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmu_tools import STATE, Slave, fmu_path, gauss_seidel

Q15 = {"q1": 15.0, "q3": 15.0}
UP = dict(zip(STATE, (math.pi / 2, 0.0, math.pi / 2, 0.0)))


def shown(x):
    """How the FMU's log prints a time (Rust's shortest round-trip form)."""
    return repr(float(x)).removesuffix(".0")


def refused(slave, t, expected):
    with pytest.raises(FMICallException):
        slave.fmu.doStep(t, 0.1)
    text = slave.messages()
    assert f"currentCommunicationPoint must be {shown(expected)} (" in text, text
    assert f"was {shown(t)}:" in text, text


@pytest.mark.parametrize("model_id", ("two_link_arm", "arm_nmpc"))
@pytest.mark.parametrize("t, why", ((0.3, "skip"), (0.15, "repeat"), (0.1, "repeat")))
def test_gap_overlap_and_repeated_point_are_refused(model_id, t, why):
    with Slave(model_id) as s:
        s.initialize(**(Q15 if model_id == "arm_nmpc" else {}))
        if model_id == "arm_nmpc":
            s.set(**UP)
        s.fmu.doStep(0.0, 0.1)
        s.fmu.doStep(0.1, 0.1)
        refused(s, t, 0.2)
        assert f"it would {why}" in s.messages()
        # The instance is in the error state: stepping on at the right time is refused too.
        with pytest.raises(FMICallException):
            s.fmu.doStep(0.2, 0.1)
        assert "Illegal call sequence" in s.messages()


@pytest.mark.parametrize("model_id", ("two_link_arm", "arm_nmpc"))
def test_first_step_must_be_at_the_start_time(model_id):
    with Slave(model_id) as s:
        s.initialize(start_time=5.0, **(Q15 if model_id == "arm_nmpc" else {}))
        refused(s, 0.0, 5)
        assert "startTime of fmi2SetupExperiment" in s.messages()


def test_plant_accepts_fmpy_master_computing_t_as_start_plus_k_dt():
    # fmpy's CS loop: t_n = start + n * output_interval, step = t_{n+1} - t_n.
    result = simulate_fmu(
        str(fmu_path("two_link_arm")), start_time=1.7, stop_time=1.7 + 31.3, output_interval=0.1
    )
    assert len(result) > 300
    assert result["time"][-1] == pytest.approx(33.0)


def test_closed_loop_master_summing_dt_is_accepted_for_300_steps():
    with Slave("arm_nmpc") as c, Slave("two_link_arm") as p:
        p.initialize()
        c.initialize(**Q15, **{k: v for k, v in UP.items()})
        commands = list(gauss_seidel(c, p, 300))
        assert len(commands) == 300
        assert "currentCommunicationPoint" not in c.messages() + p.messages()


@pytest.mark.parametrize("model_id", ("two_link_arm", "arm_nmpc"))
def test_new_sequence_after_reset_and_restored_state(model_id):
    params = Q15 if model_id == "arm_nmpc" else {}
    with Slave(model_id) as s:
        s.initialize(**params)
        s.fmu.doStep(0.0, 0.1)
        state = s.fmu.getFMUstate()
        for k in range(1, 4):
            s.fmu.doStep(0.1 * k, 0.1)
        s.fmu.setFMUstate(state)
        refused(s, 0.4, 0.1)
        assert "restored by fmi2SetFMUstate" in s.messages()
        s.fmu.setFMUstate(state)
        for k in range(1, 4):
            s.fmu.doStep(0.1 * k, 0.1)
        s.fmu.freeFMUstate(state)
        s.fmu.reset()
        s.initialize(start_time=2.0, **params)
        t = 2.0
        for _ in range(5):
            s.fmu.doStep(t, 0.1)
            t += 0.1
