"""The Rust co-simulation host (plant/tools/fmi2_host, binary ``cosim``) against the fmpy harness
(scripts/cosim.py) on the same scenarios: the same CSV columns, the same trajectory bit for bit (the
wall-clock column ``solve_time`` excepted), the same check table and the same exit status.

Both hosts load the same packaged FMUs, whose computations are deterministic, so any difference is a
difference of the masters (call order, values exchanged, time points): the tolerance is zero."""

import re
import subprocess

import numpy as np
import pytest
from bench_hosts import CLOCK_COLUMNS, cosim_binary, max_differences, run_rust

import cosim
from fmu_tools import fmu_path


@pytest.fixture(scope="module")
def binary():
    fmu_path("arm_nmpc"), fmu_path("two_link_arm")  # fail early and clearly when not built
    return cosim_binary()


def _columns(line):
    """Cells of a check-table line (columns are separated by two or more spaces)."""
    return re.split(r"\s{2,}", line.rstrip())


def _table_without_solve_times(text):
    idx = cosim.COLUMNS.index("solve med/max [ms]")
    out = []
    for line in text.splitlines():
        cells = _columns(line)
        if len(cells) == len(cosim.COLUMNS):
            del cells[idx]
        out.append(cells)
    return out


@pytest.mark.parametrize(
    "scenario, ordering, stop_time",
    [
        ("A_N20_Q15", "gauss-seidel", None),  # the default scenario, 30 s
        ("A_N20_Q15", "jacobi", 10.0),  # one step late with delay compensation
        ("B_N15_eps0.1", "gauss-seidel", 3.0),  # infeasible start: slacks, fmi2Warning steps
        ("A_N20_Q15_relative", "gauss-seidel", 5.0),  # the other angle convention
        ("task_moving_obstacle", "gauss-seidel", 8.0),  # waypoints set on both FMUs' inputs
        ("task_target_change", "jacobi", 8.0),  # a target change set on the controller's input
    ],
)
def test_rust_host_reproduces_the_fmpy_harness_bit_for_bit(binary, scenario, ordering, stop_time):
    py = cosim.simulate(scenario, stop_time=stop_time, ordering=ordering)
    rs = run_rust(binary, scenario, ordering=ordering, stop_time=stop_time)
    assert rs.header == ",".join(cosim.DTYPE.names)
    assert len(rs.data) == len(py.data)
    diffs = max_differences(py.data, rs.data)
    assert set(diffs) == set(cosim.DTYPE.names) - set(CLOCK_COLUMNS)
    worst = {k: v for k, v in diffs.items() if v != 0.0}
    assert not worst, f"{scenario} ({ordering}): columns that differ, max |python - rust|: {worst}"
    if scenario.startswith("B_"):
        assert np.any(py.data["status"] == cosim.STATUS_INFEASIBLE), "the infeasible start is not covered"
    # solve_time is the wall time of the same solves: present and positive on both sides
    solved = py.data["status"] >= 0
    assert np.all(rs.data["solve_time"][solved] > 0)


def test_rust_host_prints_the_same_check_table_and_exit_status(binary):
    sc = cosim.get_scenario(None)
    py = cosim.simulate(sc)
    chk = cosim.checks(py, sc)
    bad = cosim.mismatches(chk, sc)
    want = cosim.table([(sc["name"], chk, bad)])
    rs = run_rust(binary, sc["name"])
    got = "\n".join(rs.stdout.splitlines()[: len(want.splitlines())])
    assert _table_without_solve_times(got) == _table_without_solve_times(want)
    assert rs.returncode == (1 if bad else 0), rs.stderr


def test_rust_host_refuses_an_unknown_scenario_naming_the_known_ones(binary, tmp_path):
    with pytest.raises(RuntimeError, match="no scenario \"nope\"; known: A_N20_Q15"):
        run_rust(binary, "nope")


USER_FILE = """
[common]
stop_time = 2.0
controller = { q1 = 15.0, q3 = 15.0 }

[scenario.moved]
obstacles = [[0.75, 0.0, 0.4], [1.5, 1.5, 0.2]]
set = { plant = { damping1 = 0.05 } }
"""
SETS = ["arm_nmpc.horizon=15", "two_link_arm.M2=1.2", "arm_nmpc.target_theta1=4.71238898038469",
        "two_link_arm.theta1_0=1.4"]


def _rust(binary, *argv):
    return subprocess.run([str(binary), *argv], cwd=cosim.ROOT, capture_output=True, text=True)


def test_rust_host_reads_a_user_file_with_set_values_as_the_fmpy_harness_does(binary, tmp_path):
    path = tmp_path / "user.toml"
    path.write_text(USER_FILE)
    sc = cosim.prepare(cosim.get_scenario("moved", path), cosim.parse_set(SETS))
    py = cosim.simulate(sc)
    csv = tmp_path / "rust.csv"
    argv = ["--scenarios", str(path), "--csv", str(csv)]
    for s in SETS:
        argv += ["--set", s]
    rs = _rust(binary, *argv)
    assert rs.returncode == 0, rs.stderr
    data = np.genfromtxt(csv, delimiter=",", names=True, dtype=None)
    assert len(data) == len(py.data) == 21 and py["theta1"][0] == 1.4
    worst = {k: v for k, v in max_differences(py.data, data).items() if v != 0.0}
    assert not worst, f"columns that differ, max |python - rust|: {worst}"
    chk = cosim.checks(py, sc)
    want = cosim.table([("moved", chk, cosim.mismatches(chk, sc))])
    got = "\n".join(rs.stdout.splitlines()[: len(want.splitlines())])
    assert _table_without_solve_times(got) == _table_without_solve_times(want)
    assert f"moved: with {cosim.describe_set(sc)}" in rs.stdout


@pytest.mark.parametrize("argv, message", [
    (["--stop-time", "0.25"], 'stop time 0.25 s is not a positive multiple of dt = 0.1 s (scenario "A_N20_Q15")'),
    (["--set", "arm_nmpc.horizn=25"], 'arm_nmpc has no variable "horizn" (did you mean horizon'),
    (["--set", "arm_nmpc.horizon=2.5"], "arm_nmpc.horizon is an Integer, was '2.5'"),
    (["--set", "arm_nmpc.u1=1"], "arm_nmpc.u1 is an output; only parameters and inputs can be set"),
    (["--set", "arm_nmpc.horizon=0"], "fmi2ExitInitializationMode: horizon must be >= 1, was 0"),
    (["--set", "two_link_arm.damping1=nan"], "two_link_arm.damping1=NaN (set) refused by the FMU"),
    (["--scenarios", "missing.toml"], "cannot read missing.toml"),
    (["--scenarios", "{tmp}/typo.toml"], 'scenario "a": unknown key "contoller" (did you mean controller?)'),
])
def test_rust_host_reports_user_errors_in_one_line_with_exit_2(binary, tmp_path, argv, message):
    (tmp_path / "typo.toml").write_text("[scenario.a]\ncontoller = { horizon = 25 }\n")
    rs = _rust(binary, *[a.replace("{tmp}", str(tmp_path)) for a in argv])
    assert rs.returncode == 2 and rs.stdout == "", rs.stdout + rs.stderr
    lines = rs.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("cosim: ") and message in lines[0], rs.stderr
