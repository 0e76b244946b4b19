"""Checks of the acados peer (scripts/peer_acados.py): its OCP must be IPOPT's (scripts/peer_casadi.py),
or bench_peer.py compares different problems. The acados solvers are generated and compiled for real
(make + gcc) into a temporary directory, with the wheel that scripts/venv.sh installs."""

import json
from pathlib import Path

import casadi
import numpy as np
import pytest

import bench_peer
import peer_acados as pa
import peer_casadi as pc

# IPOPT runs to tol 1e-8, acados to 1e-6 in each KKT residual; the plans agree far closer than this.
PLAN_TOL = 1e-3
COST_RTOL = 1e-6


def _ipopt_first_solve(setup):
    status, cost, xs, us = pc.first_solve(setup)
    assert status == "Solve_Succeeded"
    return cost, xs, us


@pytest.fixture(scope="module")
def build_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("acados")


@pytest.fixture(scope="module")
def a20():
    setup = bench_peer.build_scenario("A20Q15")
    return setup, _ipopt_first_solve(setup)


def test_acados_runs_on_requirements_casadi_not_the_wheels():
    pa.load()
    site = pa.acados_site().resolve()
    assert not Path(casadi.__file__).resolve().is_relative_to(site), casadi.__file__
    assert casadi.__version__ == "3.8.2"


@pytest.mark.parametrize("variant", sorted(pa.VARIANTS))
def test_first_step_of_a20q15_is_ipopts_solution(a20, build_dir, variant):
    """The cold first step from the interpolation guess (RTI iterated to the tolerances): same plan
    and same objective J as IPOPT, so dynamics, costs, constraints and horizon are the same."""
    setup, (cost, xs, us) = a20
    built = pa.build_solver(setup, variant, build_dir)
    status, plan_x, plan_u = pa.first_solve(setup, built)
    assert status == 0, pa.ACADOS_STATUS_NAMES.get(status, status)
    assert np.max(np.abs(plan_x - xs)) <= PLAN_TOL
    assert np.max(np.abs(plan_u - us)) <= PLAN_TOL
    assert built["solver"].get_cost() == pytest.approx(cost, rel=COST_RTOL)
    # the plan passes the obstacle counter-clockwise, as IPOPT's and ours do
    assert plan_x[-1, 0] > plan_x[0, 0] + np.pi


def test_b20eps001_started_at_ipopts_first_solution_stays_there(build_dir):
    """Approach B's terminal region too: from IPOPT's first-step plan (duals zero), acados' exact-
    Hessian SQP returns to that plan. (From the interpolation guess it does not converge: that is
    the benchmark's finding, not the OCP's difference.)"""
    setup = bench_peer.build_scenario("B20eps001")
    cost, xs, us = _ipopt_first_solve(setup)
    built = pa.build_solver(setup, "sqp_exact", build_dir)
    solver = built["solver"]
    solver.reset()
    pa.set_guess(setup, solver, xs, us)
    x0 = pc.default_x0(setup["convention"])
    status, _, _ = pa.solve(built, setup, x0, pc.equivalent_target(setup["target"], xs[-1]), cold=True)
    plan_x, plan_u = pa.get_plan(setup, solver)
    assert status == 0, pa.ACADOS_STATUS_NAMES.get(status, status)
    assert np.max(np.abs(plan_x - xs)) <= PLAN_TOL
    assert np.max(np.abs(plan_u - us)) <= PLAN_TOL
    assert solver.get_cost() == pytest.approx(cost, rel=COST_RTOL)
    e_n = pc.wrapped_error(plan_x[-1], setup["target"])
    assert e_n @ e_n <= setup["eps"] + 1e-6


def test_cost_scaling_is_one_so_the_objective_is_j(a20):
    """acados scales stage costs by the time step; the peer sets steps of 1 (its dynamics carry dt)."""
    setup, _ = a20
    ocp = pa.build_ocp(setup, "sqp_gn")
    assert ocp.solver_options.tf == setup["N"]
    assert np.allclose(np.diag(ocp.cost.W), 2.0 * np.r_[setup["q"], setup["r"]])


def test_bench_peer_runs_every_peer_and_reports_its_failures(tmp_path, capsys):
    """bench_peer.py end to end on a short loop: each peer's column, the ratio rows against ours
    (here IPOPT's own steps as ours' JSON), and the acados settings it ran with."""
    setup = bench_peer.build_scenario("A20Q15")
    run = pc.closed_loop(setup, pc.default_x0(setup["convention"]), 0.5)
    ours = tmp_path / "ours.json"
    ours.write_text(json.dumps({"scenario": "A20Q15", "steps": run["steps"]}))
    args = ["--scenario", "A20Q15", "--stop-time", "0.5", "--ours-json", str(ours)]
    assert bench_peer.main(args + ["--acados-build-dir", str(tmp_path / "acados")]) == 0
    text = capsys.readouterr().out
    for label in ("IPOPT", *pa.LABELS.values()):
        assert label in text
        assert f"{label}/ours" in text
    assert "HPIPM mode BALANCE" in text and "nlp_solver_max_iter 100" in text
    assert "failed steps (status != 0)" in text and "cold first step [ms]" in text
