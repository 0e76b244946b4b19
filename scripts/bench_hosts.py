"""Benchmark the two co-simulation hosts on the same closed loop: the Rust host (``plant/tools/fmi2_host``,
binary ``cosim``) against the fmpy harness (``scripts/cosim.py``), both loading the packaged FMUs.

Usage (from the repository root, after ``source scripts/venv.sh`` and ``$PY scripts/build_fmus.py``)::

    $PY scripts/bench_hosts.py                          # default scenario, 30 s, Gauss-Seidel, 3 rounds
    $PY scripts/bench_hosts.py --scenario B_N15_eps0.1 --ordering jacobi --repeats 5

Each round runs both hosts once, alternating, and the best round of each is reported. Times:

- ``wall``: the whole run as the host measures it (instantiation, initialisation and every step),
  ``Result.wall_time`` in Python, the ``wall time`` line of ``cosim`` on stderr in Rust;
- ``solve``: the sum of the controller's own ``solve_time`` outputs (the NMPC inside the FMU, the same
  binary in both hosts);
- ``host``: ``wall - solve``, what the master, the plant FMU and the FMI calls cost.

The ratio of the walls is the end-to-end speed-up; the ratio of the hosts is the speed-up of the
part the host controls. The two runs are also checked to agree (state and command bit for bit).
"""

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import cosim  # noqa: E402
from fmu_tools import FMU_DIR, ROOT  # noqa: E402

WALL_LINE = re.compile(r"^(?P<name>\S+): (?P<rows>\d+) rows, wall time (?P<wall>[0-9.]+) s \(fmi2_host")
#: columns that depend on the wall clock, not on the numbers (excluded from agreement)
CLOCK_COLUMNS = ("solve_time",)


def cosim_binary():
    """Build the Rust ``cosim`` binary in release (a no-op when it is fresh) and return its path."""
    proc = subprocess.run(
        ["cargo", "build", "--release", "-p", "fmi2_host", "--bin", "cosim",
         "--message-format=json-render-diagnostics"],
        cwd=ROOT, stdout=subprocess.PIPE, text=True,
    )
    if proc.returncode != 0:
        raise RuntimeError(f"cargo build of the cosim binary failed (exit {proc.returncode})")
    for line in proc.stdout.splitlines():
        msg = json.loads(line)
        if (msg.get("reason") == "compiler-artifact" and msg["target"]["name"] == "cosim"
                and "bin" in msg["target"]["kind"] and msg.get("executable")):
            return Path(msg["executable"])
    raise RuntimeError("cargo reported no cosim executable")


@dataclass
class RustRun:
    """One run of the Rust ``cosim`` binary."""

    returncode: int
    stdout: str
    stderr: str
    #: the trajectory it wrote (a structured array with cosim.py's column names)
    data: np.ndarray
    #: its own wall time of the run [s]
    wall_time: float
    #: the CSV header line
    header: str


def run_rust(binary, scenario, ordering="gauss-seidel", stop_time=None, fmu_dir=FMU_DIR):
    """Run one scenario through the Rust host and read back its CSV."""
    with tempfile.TemporaryDirectory(prefix="cosim_rs_") as tmp:
        csv = Path(tmp) / "run.csv"
        cmd = [str(binary), "--scenario", scenario, "--ordering", ordering, "--csv", str(csv),
               "--fmu-dir", str(fmu_dir)]
        if stop_time is not None:
            cmd += ["--stop-time", repr(float(stop_time))]
        proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if proc.returncode not in (0, 1):
            raise RuntimeError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n{proc.stderr}")
        data = np.genfromtxt(csv, delimiter=",", names=True, dtype=None)
        header = csv.read_text().splitlines()[0]
    walls = [m for m in map(WALL_LINE.match, proc.stderr.splitlines()) if m]
    if len(walls) != 1:
        raise RuntimeError(f"cosim printed {len(walls)} wall time lines:\n{proc.stderr}")
    return RustRun(proc.returncode, proc.stdout, proc.stderr, data, float(walls[0]["wall"]), header)


def max_differences(py_data, rs_data):
    """{column: max |python - rust|} over every column but the wall-clock ones (NaN == NaN)."""
    out = {}
    for name in py_data.dtype.names:
        if name in CLOCK_COLUMNS:
            continue
        a = np.asarray(py_data[name], dtype=float)
        b = np.asarray(rs_data[name], dtype=float)
        if a.shape != b.shape:
            out[name] = np.inf
            continue
        both_nan = np.isnan(a) & np.isnan(b)
        d = np.where(both_nan, 0.0, np.abs(a - b))
        out[name] = float(np.max(np.where(np.isnan(d), np.inf, d))) if d.size else 0.0
    return out


def bench(scenario=None, ordering="gauss-seidel", stop_time=None, repeats=3):
    """Time both hosts on one scenario; return a dict of the best times, ratios and agreement."""
    sc = cosim.get_scenario(scenario)
    binary = cosim_binary()
    best = {"python": None, "rust": None}
    worst_diff = 0.0
    for _ in range(repeats):
        started = time.perf_counter()
        py = cosim.simulate(sc, stop_time=stop_time, ordering=ordering)
        py_process = time.perf_counter() - started
        started = time.perf_counter()
        rs = run_rust(binary, sc["name"], ordering=ordering, stop_time=stop_time)
        rs_process = time.perf_counter() - started
        diffs = max_differences(py.data, rs.data)
        worst_diff = max(worst_diff, max(diffs.values()))
        for host, wall, process, solve in (
            ("python", py.wall_time, py_process, np.nansum(py.data["solve_time"])),
            ("rust", rs.wall_time, rs_process, np.nansum(rs.data["solve_time"])),
        ):
            row = {"wall": wall, "process": process, "solve": float(solve), "host": wall - float(solve)}
            if best[host] is None or row["wall"] < best[host]["wall"]:
                best[host] = row
    return {
        "scenario": sc["name"],
        "ordering": ordering,
        "steps": len(py.data) - 1,
        "repeats": repeats,
        "python": best["python"],
        "rust": best["rust"],
        "wall_ratio": best["python"]["wall"] / best["rust"]["wall"],
        "host_ratio": best["python"]["host"] / best["rust"]["host"],
        "max_difference": worst_diff,
    }


def report(r):
    """The benchmark as printable lines."""
    lines = [
        f"closed loop {r['scenario']} ({r['ordering']}, {r['steps']} steps), best of {r['repeats']} rounds",
        f"{'host':<26} {'wall [s]':>9} {'solve [s]':>10} {'host [s]':>9} {'per step [us]':>14}",
    ]
    for key, label in (("python", "fmpy (scripts/cosim.py)"), ("rust", "fmi2_host (cosim)")):
        b = r[key]
        lines.append(
            f"{label:<26} {b['wall']:9.3f} {b['solve']:10.3f} {b['host']:9.3f} "
            f"{1e6 * b['host'] / r['steps']:14.1f}"
        )
    lines.append(f"wall ratio python/rust: {r['wall_ratio']:.2f}   host ratio python/rust: {r['host_ratio']:.2f}")
    lines.append(f"max difference of the trajectories (solve_time excluded): {r['max_difference']:.3g}")
    return lines


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario name (default: the file's default)")
    parser.add_argument("--ordering", choices=cosim.ORDERINGS, default="gauss-seidel")
    parser.add_argument("--stop-time", type=float, help="stop time [s] (default: the scenario's)")
    parser.add_argument("--repeats", type=int, default=3, help="rounds per host (default 3)")
    parser.add_argument("--json", metavar="PATH", help="also write the result as JSON")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, was {args.repeats}")
    r = bench(args.scenario, args.ordering, args.stop_time, args.repeats)
    print("\n".join(report(r)))
    if args.json:
        Path(args.json).write_text(json.dumps(r, indent=2) + "\n")
    return 0 if r["max_difference"] == 0.0 else 1


if __name__ == "__main__":
    sys.exit(main())
