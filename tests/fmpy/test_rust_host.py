"""The Rust co-simulation host (plant/fmi2_host, binary ``cosim``) against the fmpy harness
(scripts/cosim.py) on the same scenarios: the same CSV columns, the same trajectory bit for bit (the
wall-clock column ``solve_time`` excepted), the same check table and the same exit status.

Both hosts load the same packaged FMUs, whose computations are deterministic, so any difference is a
difference of the masters (call order, values exchanged, time points): the tolerance is zero."""

import re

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
