"""Plot a closed-loop run of scripts/cosim.py in the paper's layout (Figs. 3-7), and animate the arm.

``plot_run(result, outdir)`` writes ``trajectory.png`` ((a) the arm in Cartesian space with the
obstacles and fading snapshots every 0.5 s, (b) angles, (c) angular velocities with their limits,
(d) torques with their limits) and ``solver.png`` (controller status, solve time, plant and
predicted clearance) and returns their paths; ``animate(result, path)`` writes an animated GIF of the
motion. The obstacles drawn are the plant's (filled), and where a ``--set`` gave the controller other
circles, the controller's (dashed).
"""

import argparse
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import cosim  # noqa: E402
from PIL import Image  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

SNAPSHOT_EVERY = 0.5  # [s]
STATUS_NAMES = {0: "solved", 1: "inexact", 2: "infeasible", 3: "fallback"}


def _equivalent(target, final):
    """The representative target + 2 pi k nearest to where the run ended (the one it converged to)."""
    return target + 2 * math.pi * round((final - target) / (2 * math.pi))


def _obstacles(ax, scenario):
    plant = cosim.obstacles_seen(scenario, "two_link_arm")
    for x, y, r in plant:
        ax.add_patch(Circle((x, y), r, facecolor="tab:red", alpha=0.35, edgecolor="tab:red"))
    # a controller told of other circles than the plant has (a --set of one FMU): its view, dashed
    for x, y, r in cosim.obstacles_seen(scenario, "arm_nmpc"):
        if (x, y, r) not in plant:
            ax.add_patch(Circle((x, y), r, fill=False, edgecolor="tab:purple", ls="--", lw=1.2))


def _arm_axes(ax, scenario):
    reach = scenario["arm"]["L1"] + scenario["arm"]["L2"]
    ax.set_xlim(-1.15 * reach, 1.15 * reach)
    ax.set_ylim(-1.15 * reach, 1.15 * reach)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(alpha=0.3)
    _obstacles(ax, scenario)


def plot_run(result, outdir):
    """Write trajectory.png and solver.png of a run under ``outdir``; return their paths."""
    sc, d = result.scenario, result.data
    ctl = sc["controller"]
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    t = d["time"]
    title = f"{sc['name']}: {sc['title']} ({result.ordering})"
    if cosim.describe_set(sc):
        title += f"\nwith {cosim.describe_set(sc)}"

    # fixed margins: tight_layout would draw each figure once more just to measure it
    fig, axs = plt.subplots(2, 2, figsize=(12, 9))
    top = 0.92 if "\n" not in title else 0.895
    fig.subplots_adjust(left=0.06, right=0.985, bottom=0.06, top=top, wspace=0.2, hspace=0.25)
    fig.suptitle(title, fontsize=11)

    ax = axs[0, 0]
    _arm_axes(ax, sc)
    ax.plot(d["tip_x"], d["tip_y"], color="0.6", lw=0.8, label="tip path")
    every = max(1, int(round(SNAPSHOT_EVERY / (t[1] - t[0]))))
    # snapshots over the motion only: once the arm rests they would pile up on the final one
    moving = np.flatnonzero(np.hypot(d["omega1"], d["omega2"]) > 0.05)
    last = min(len(t) - 1, (moving[-1] + every) if moving.size else 0)
    idx = list(range(0, last + 1, every))
    for j, i in enumerate(idx):
        s = j / max(len(idx) - 1, 1)
        ax.plot([0, d["elbow_x"][i], d["tip_x"][i]], [0, d["elbow_y"][i], d["tip_y"][i]], "-o",
                color="tab:blue", alpha=0.1 + 0.5 * s, lw=1.2, ms=3)
    for i, color, name in ((0, "tab:blue", "start"), (len(t) - 1, "tab:red", f"t = {t[-1]:.0f} s")):
        ax.plot([0, d["elbow_x"][i], d["tip_x"][i]], [0, d["elbow_y"][i], d["tip_y"][i]], "-o",
                color=color, lw=2.5, ms=5, label=name)
    ax.plot(0, 0, "ks", ms=6)
    ax.set_title(f"(a) arm every {SNAPSHOT_EVERY} s to t = {t[last]:.1f} s (fading = early)")
    ax.legend(loc="lower left", fontsize=8)

    ax = axs[0, 1]
    for name, tg, color in (("theta1", sc["target"][0], "tab:blue"), ("theta2", sc["target"][1], "tab:orange")):
        ax.plot(t, d[name], color=color, label=name)
        ax.axhline(_equivalent(tg, d[name][-1]), color=color, ls="--", lw=0.8, label=f"{name} target")
    ax.set_title("(b) angles (unwrapped; target = the equivalent representative)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[rad]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axs[1, 0]
    for name, lim, color in (("omega1", ctl["omega1_max"], "tab:blue"), ("omega2", ctl["omega2_max"], "tab:orange")):
        ax.plot(t, d[name], color=color, label=name)
        ax.axhline(lim, color=color, ls=":", lw=0.8)
        ax.axhline(-lim, color=color, ls=":", lw=0.8)
    ax.set_title("(c) angular velocities and limits" + ("" if ctl["state_constraints"] else " (not constrained)"))
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[rad/s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)

    ax = axs[1, 1]
    for name, lim, color in (("u1", ctl["u1_max"], "tab:blue"), ("u2", ctl["u2_max"], "tab:orange")):
        ax.step(t, d[name], where="post", color=color, label=name)
        ax.axhline(lim, color=color, ls=":", lw=0.8)
        ax.axhline(-lim, color=color, ls=":", lw=0.8)
    ax.set_title("(d) torques applied and limits")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[N m]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    traj = outdir / "trajectory.png"
    fig.savefig(traj, dpi=110)
    plt.close(fig)

    fig, axs = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    fig.subplots_adjust(left=0.13, right=0.98, bottom=0.07, top=top - 0.01, hspace=0.2)
    fig.suptitle(title, fontsize=11)
    solved = d["status"] >= 0
    ax = axs[0]
    ax.step(t[solved], d["status"][solved], where="post", color="k")
    ax.set_yticks(list(STATUS_NAMES), [f"{k} {v}" for k, v in STATUS_NAMES.items()])
    ax.set_ylim(-0.3, 3.3)
    ax.set_title("controller status")
    ax.grid(alpha=0.3)
    ax = axs[1]
    ax.semilogy(t[solved], 1e3 * np.maximum(d["solve_time"][solved], 1e-6), ".-", ms=3)
    ax.set_ylabel("solve time [ms]")
    ax.grid(alpha=0.3, which="both")
    ax = axs[2]
    ax.plot(t[1:], d["clearance"][1:], label="plant: min over each step")
    pc = np.where(np.isfinite(d["predicted_clearance"]), d["predicted_clearance"], np.nan)
    ax.plot(t, pc, lw=0.8, ls="--", label="controller: predicted (nodes 1..N)")
    ax.axhline(0, color="tab:red", lw=1)
    ax.set_ylabel("clearance [m]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    solver = outdir / "solver.png"
    fig.savefig(solver, dpi=110)
    plt.close(fig)
    return [traj, solver]


def animate(result, path, every=2, fps=10):
    """Write an animated GIF of the arm (every ``every``-th communication point); return its path."""
    sc, d = result.scenario, result.data
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(4.5, 4.5))
    _arm_axes(ax, sc)
    ax.set_title(sc["name"], fontsize=10)
    (trail,) = ax.plot([], [], color="0.6", lw=0.8)
    (arm,) = ax.plot([], [], "-o", color="tab:blue", lw=2.5, ms=5)
    label = ax.text(0.02, 0.95, "", transform=ax.transAxes, fontsize=9, va="top")
    # frames over the motion and one second after: a resting arm makes identical frames
    moving = np.flatnonzero(np.hypot(d["omega1"], d["omega2"]) > 0.05)
    hold = int(round(1.0 / (d["time"][1] - d["time"][0]))) if len(d) > 1 else 0
    last = min(len(d) - 1, (moving[-1] + hold) if moving.size else 0)
    frames = list(range(0, last + 1, every))

    def draw(i):
        trail.set_data(d["tip_x"][: i + 1], d["tip_y"][: i + 1])
        arm.set_data([0, d["elbow_x"][i], d["tip_x"][i]], [0, d["elbow_y"][i], d["tip_y"][i]])
        label.set_text(f"t = {d['time'][i]:4.1f} s  u = ({d['u1'][i]:+5.1f}, {d['u2'][i]:+5.1f}) N m")
        return trail, arm, label

    # blitting by hand: the axes, obstacles and labels are drawn once and each frame redraws only the
    # arm, its trail and the time label (a full redraw per frame is what makes a GIF take a minute)
    fig.set_dpi(72)
    fig.canvas.draw()
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        fig.canvas.restore_region(background)
        for artist in draw(i):
            ax.draw_artist(artist)
        rgba = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()).quantize(colors=64, method=Image.Quantize.FASTOCTREE))
    plt.close(fig)
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)
    return path


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", help="scenario name (default: the default scenario)")
    parser.add_argument("--gif", action="store_true", help="also write the animated GIF")
    args = parser.parse_args()
    res = cosim.simulate(args.scenario, progress=True)
    outdir = cosim.RESULTS / res.scenario["name"]
    paths = plot_run(res, outdir)
    if args.gif:
        paths.append(animate(res, outdir / "arm.gif"))
    for p in paths:
        print(p)


if __name__ == "__main__":
    main()
