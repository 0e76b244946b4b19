"""scripts/bench_fmu_step.py couples the real FMUs through fmpy's low-level API; these check what it
runs (the pinned OCP, swept rows on by default and off on request) and that it reports, not how fast."""

import bench_fmu_step as bfs


def test_fmu_loop_runs_the_peers_ocp_with_and_without_swept_rows():
    on = bfs.fmu_loop(0.5)
    off = bfs.fmu_loop(0.5, swept=False)
    for run, swept in ((on, True), (off, False)):
        p = run["parameters"]
        assert (p["approach"], p["horizon"], p["integrator"], p["q1"], p["q3"]) == (0, 20, 0, 15.0, 15.0)
        assert bool(p["swept_clearance"]) is swept
        assert len(run["steps"]) == 5
        for s in run["steps"]:
            assert s["status"] == 0 and s["iterations"] >= 1
            # the FMU's solve happens inside the timed doStep call
            assert s["do_step"] >= s["solve_time"] > 0.0
            assert max(abs(u) for u in s["u"]) <= 10.0
        assert run["overhead"]["get_real_1"] > 0.0
    # the plant moved under the controller's commands: theta1 rises counter-clockwise
    assert on["steps"][-1]["x"][0] > on["steps"][0]["x"][0]


def test_bench_fmu_step_prints_the_ratios_against_ipopt(capsys):
    assert bfs.main(["--rounds", "1", "--stop-time", "0.3"]) == 0
    text = capsys.readouterr().out
    assert "IPOPT / ctrl.doStep (swept rows on): median" in text
    assert "fmpy setReal(4) + getReal(2)" in text
    assert "swept_clearance = 1" in text or "swept_clearance = True" in text
