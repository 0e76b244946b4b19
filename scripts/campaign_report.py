"""The report of a campaign (``scripts/campaign.py``): ``DIR/report.html`` and its PNGs.

What a validation engineer signs a release off from: the outcome counts, the convergence-time and
minimum-clearance distributions, every penetration with its problem id and the command that replays
it, the solve-time CDF against the sampling time, the status counts and the worst problems.
``python scripts/campaign_report.py DIR`` rewrites the report from ``DIR/results.parquet``.
"""

import argparse
import html
import json
import math
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from fmu_tools import ROOT, STATUS_NAMES  # noqa: E402

PENETRATION = -1e-6
DT = 0.1
WORST = 15


def columns(table):
    """A pyarrow Table as {name: numpy array} (None as NaN in numbers, '' in strings)."""
    out = {}
    for name in table.column_names:
        values = table.column(name).to_pylist()
        if all(v is None or isinstance(v, str) for v in values):
            out[name] = np.array(["" if v is None else v for v in values], dtype=object)
        elif all(v is None or isinstance(v, bool) for v in values):
            out[name] = np.array([bool(v) for v in values])
        else:
            out[name] = np.array([math.nan if v is None else v for v in values], dtype=float)
    return out


def _shown(path):
    path = Path(path).resolve()
    return path.relative_to(ROOT) if path.is_relative_to(ROOT) else path


def replay_command(meta, problem_id):
    return f"python {_shown(ROOT / 'scripts' / 'campaign.py')} {_shown(meta['file'])} --seed {meta['seed']} --replay {problem_id}"


def _ok(c):
    return c["error"] == ""


def _figures(c, out):
    ok = _ok(c)
    paths = []

    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    conv = c["convergence_time"][ok & c["converged"]]
    ax = axes[0]
    if conv.size:
        ax.hist(conv, bins=40, color="tab:blue")
    else:
        ax.text(0.5, 0.5, "no problem converged", ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("convergence time [s]")
    ax.set_ylabel("problems")
    n_ok = int(ok.sum())
    ax.set_title(f"converged: {conv.size} of {n_ok} problems")
    ax = axes[1]
    err = c["final_error"][ok]
    err = err[np.isfinite(err)]
    if err.size:
        ax.hist(err, bins=50, color="tab:purple")
    ax.axvline(0.05, color="k", ls="--", lw=1, label="tolerance 0.05")
    ax.set_xlabel("|x - x_target| at the stop time (angles wrapped)")
    ax.set_ylabel("problems")
    ax.set_title("final error")
    ax.legend()
    ax = axes[2]
    clear = c["min_clearance"][ok]
    finite = clear[np.isfinite(clear)]
    if finite.size:
        bins = np.linspace(min(finite.min(), -1e-3), finite.max(), 61)
        ax.hist(finite[finite >= PENETRATION], bins=bins, color="tab:green", label="clear")
        ax.hist(finite[finite < PENETRATION], bins=bins, color="tab:red", label="penetration")
        ax.legend()
    ax.axvline(0.0, color="k", lw=1)
    ax.set_xlabel("minimum plant clearance over the run [m]")
    ax.set_ylabel("problems")
    ax.set_yscale("log")
    ax.set_title(f"penetrations (< {PENETRATION:g} m): {int(np.sum(finite < PENETRATION))}")
    fig.tight_layout()
    paths.append(out / "outcomes.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    ax = axes[0]
    for name, label in (("solve_time_median", "median per problem"), ("solve_time_max", "worst per problem")):
        v = np.sort(c[name][ok])
        v = v[np.isfinite(v)]
        if v.size:
            ax.step(1e3 * v, np.arange(1, v.size + 1) / v.size, where="post", label=label)
    ax.axvline(1e3 * DT, color="tab:red", ls="--", label=f"sampling time {1e3 * DT:.0f} ms")
    ax.set_xscale("log")
    ax.set_xlabel("solve time [ms]")
    ax.set_ylabel("fraction of problems")
    ax.set_ylim(0.0, 1.02)
    ax.set_title("solve-time CDF (load-dependent)")
    ax.legend(loc="lower right")
    ax = axes[1]
    counts = [int(np.nansum(c[f"status_{s}"][ok])) for s in range(len(STATUS_NAMES))]
    names = [f"{s} {name}" for s, name in enumerate(STATUS_NAMES)]
    bars = ax.bar(names, counts, color=["tab:green", "tab:olive", "tab:orange", "tab:red", "tab:purple"])
    ax.bar_label(bars, labels=[str(v) for v in counts])
    ax.set_yscale("symlog")
    ax.set_ylim(0, 10 * max(counts + [1]))  # room for the bar labels under the title
    ax.set_ylabel("steps")
    ax.set_title(f"controller status over {sum(counts)} steps")
    fig.tight_layout()
    paths.append(out / "solver.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    return paths


def _table(headers, rows):
    head = "".join(f"<th>{html.escape(h)}</th>" for h in headers)
    body = "".join("<tr>" + "".join(f"<td>{cell}</td>" for cell in r) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _params(c, i):
    return ", ".join(f"{html.escape(n[2:])} = {html.escape(_fmt(c[n][i]))}" for n in c if n.startswith("p."))


def _fmt(v):
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def summary(c):
    """The headline numbers (also for the README)."""
    ok = _ok(c)
    n = len(c["problem_id"])
    pen = ok & (c["min_clearance"] < PENETRATION)
    return {
        "problems": n,
        "errors": int((~ok).sum()),
        "converged": int((ok & c["converged"]).sum()),
        "penetrations": int(pen.sum()),
        "penetrations_silent": int((pen & (c["silent_collisions"] > 0)).sum()),
        "deepest_penetration": float(np.max(c["penetration_depth"][ok])) if ok.any() else math.nan,
        "violations": int(np.nansum(c["violations"][ok])) if "violations" in c else 0,
        "silent_collisions": int(np.nansum(c["silent_collisions"][ok])) if "silent_collisions" in c else 0,
        "inexact_predicting_collision": int(np.nansum(c["inexact_predicting_collision"][ok])) if ok.any() else 0,
        "steps": int(np.nansum(c["steps"][ok])) if ok.any() else 0,
        "status": [int(np.nansum(c[f"status_{s}"][ok])) if ok.any() else 0
                   for s in range(len(STATUS_NAMES))],
        "convergence_time_median": float(np.nanmedian(c["convergence_time"][ok & c["converged"]]))
        if (ok & c["converged"]).any() else math.nan,
        "solve_time_max": float(np.nanmax(c["solve_time_max"][ok])) if ok.any() else math.nan,
        "problems_over_dt": int(np.sum(c["solve_time_max"][ok] > DT)) if ok.any() else 0,
    }


def write_report(table, out, meta, run=None):
    """Write report.html (+ PNGs, summary.json) into ``out`` from the results table; return its path."""
    out = Path(out)
    c = columns(table)
    if "converged" not in c:  # every problem failed: no outcome columns
        for name in ("converged",):
            c[name] = np.zeros(len(c["problem_id"]), dtype=bool)
        for name in ("convergence_time", "min_clearance", "penetration_depth", "solve_time_median",
                     "solve_time_max", "cost", "final_error", "violations", "silent_collisions",
                     "inexact_predicting_collision", "steps", "penetration_steps", "penetration_time",
                     *(f"status_{s}" for s in range(len(STATUS_NAMES)))):
            c[name] = np.full(len(c["problem_id"]), math.nan)
        c.setdefault("findings", np.array([""] * len(c["problem_id"]), dtype=object))
    c["converged"] = c["converged"].astype(bool)
    figs = _figures(c, out)
    s = summary(c)
    ok = _ok(c)
    ids = c["problem_id"].astype(int)

    pen = np.flatnonzero(ok & (c["min_clearance"] < PENETRATION))
    pen = pen[np.argsort(c["min_clearance"][pen])]
    pen_rows = [(ids[i], f"{c['min_clearance'][i]:.4f}", f"{c['penetration_time'][i]:.1f}",
                 int(c["penetration_steps"][i]), int(c["status_2"][i]), int(c["status_3"][i]),
                 int(c["silent_collisions"][i]), f"<code>{html.escape(replay_command(meta, ids[i]))}</code>")
                for i in pen]
    find = np.flatnonzero(ok & ((c["violations"] > 0) | (c["silent_collisions"] > 0)
                                | (c["inexact_predicting_collision"] > 0)))
    find_rows = [(ids[i], int(c["violations"][i]), int(c["silent_collisions"][i]),
                  int(c["inexact_predicting_collision"][i]),
                  f"<pre>{html.escape(str(c['findings'][i]))}</pre>",
                  f"<code>{html.escape(replay_command(meta, ids[i]))}</code>") for i in find]
    err = np.flatnonzero(~ok)
    err_rows = [(ids[i], f"<pre>{html.escape(str(c['error'][i])[:600])}</pre>",
                 f"<code>{html.escape(replay_command(meta, ids[i]))}</code>") for i in err]

    def worst(key, reverse, label):
        idx = np.flatnonzero(ok & np.isfinite(c[key]))
        idx = idx[np.argsort(c[key][idx])]
        if reverse:
            idx = idx[::-1]
        rows = [(ids[i], _fmt(float(c[key][i])), "yes" if c["converged"][i] else "no", _fmt(float(c["min_clearance"][i])),
                 _params(c, i), f"<code>{html.escape(replay_command(meta, ids[i]))}</code>") for i in idx[:WORST]]
        return f"<h3>{label}</h3>" + _table(["problem", key, "converged", "min clearance [m]", "parameters", "replay"], rows)

    not_conv = int((ok & ~c["converged"]).sum())
    run_line = ""
    if run and run.get("seconds"):
        rate = run["problems"] / run["seconds"] if run["seconds"] > 0 else 0.0
        run_line = (f"<p>This run: {run['problems']} problems in {run['seconds']:.0f} s on {run['workers']} "
                    f"workers ({rate:.2f} problems/s).</p>")
    st = s["status"]
    page = f"""<!doctype html><html><head><meta charset="utf-8"><title>{html.escape(meta['title'])}</title>
<style>body{{font-family:sans-serif;max-width:1200px;margin:auto}} table{{border-collapse:collapse;font-size:90%}}
td,th{{border:1px solid #ccc;padding:2px 6px;vertical-align:top}} pre{{margin:0;white-space:pre-wrap}}</style></head><body>
<h1>Campaign: {html.escape(meta['title'])}</h1>
<p>File <code>{html.escape(str(_shown(meta['file'])))}</code>, seed {meta['seed']}, {s['problems']} problems in
<code>results.parquet</code>. Closed loops of the FMUs <code>arm_nmpc</code> and <code>two_link_arm</code>
(fmpy, Gauss-Seidel). Timing columns (solve times, wall time) depend on the machine's load; every other
column depends only on the campaign file, the seed and the problem id.</p>
{run_line}
<h2>Outcome</h2>
{_table(["problems", "loop errors", "converged", "not converged", "penetrations (of which silent)", "deepest [m]",
         "assertion violations", "silent collisions", "status 1 predicting collision",
         "steps: 0 / 1 / 2 / 3", "problems with a solve > dt"],
        [(s['problems'], s['errors'], s['converged'], not_conv, f"{s['penetrations']} ({s['penetrations_silent']})",
          f"{s['deepest_penetration']:.4f}",
          s['violations'], s['silent_collisions'], s['inexact_predicting_collision'],
          f"{st[0]} / {st[1]} / {st[2]} / {st[3]}", s['problems_over_dt'])])}
<p>Converged: |x - x_target| &lt; 0.05 (angles wrapped) from some time to the end, for at least 1 s.
Penetration: the plant's dense clearance below {PENETRATION:g} m. Silent collision: deeper than 1e-4 m on a
step reported 0/1 with the previous step 0/1 (the reliability Monte Carlo's assertion).</p>
<img src="{figs[0].name}"><img src="{figs[1].name}">
<h2>Penetrations ({len(pen_rows)})</h2>
{_table(["problem", "min clearance [m]", "at t [s]", "steps below 0", "infeasible steps", "fallback steps",
         "silent collisions", "replay"], pen_rows) if pen_rows else "<p>None.</p>"}
<h2>Assertion findings ({len(find_rows)})</h2>
{_table(["problem", "violations", "silent collisions", "status 1 predicting collision", "first findings", "replay"],
        find_rows) if find_rows else "<p>None.</p>"}
<h2>Loop errors ({len(err_rows)})</h2>
{_table(["problem", "error", "replay"], err_rows) if err_rows else "<p>None.</p>"}
<h2>Worst problems</h2>
{worst("min_clearance", False, "Smallest clearance")}
{worst("final_error", True, "Largest final error")}
{worst("cost", True, "Largest closed-loop cost")}
{worst("solve_time_max", True, "Slowest worst solve (load-dependent)")}
</body></html>
"""
    path = out / "report.html"
    path.write_text(page)
    (out / "summary.json").write_text(json.dumps({**s, "run": run or {}}, indent=1))
    return path


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dir", help="campaign output directory (holds results.parquet and campaign.json)")
    args = parser.parse_args(argv)
    import pyarrow.parquet as pq

    out = Path(args.dir)
    meta = json.loads((out / "campaign.json").read_text())
    print(write_report(pq.read_table(out / "results.parquet"), out, meta))
    return 0


if __name__ == "__main__":
    sys.exit(main())
