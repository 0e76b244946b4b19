"""The obstacles of the scripts, as arm_model::obstacle has them for the FMUs: one naming scheme of
the obstacle variables (``obstacle_x``, ``obstacle2_x``, ...) and one exact whole-body clearance
``d - r`` of both links to circles (DESIGN.md section 3), vectorised over states.

An obstacle is a circle ``(x, y, r)``; a state is ``[theta1, omega1, theta2, omega2]`` in the
absolute convention, or the relative one with ``relative=True``.
"""

import math

import numpy as np

#: most obstacles either FMU takes (arm_model::obstacle::MAX_OBSTACLES)
MAX_OBSTACLES = 8

#: the components of one obstacle's variables, in value-reference order
COMPONENTS = ("x", "y", "r")


def name(i, component):
    """FMU variable of component ``x``, ``y`` or ``r`` of obstacle ``i`` (0-based)."""
    return f"obstacle_{component}" if i == 0 else f"obstacle{i + 1}_{component}"


def parameters(obstacles):
    """``obstacle_count`` and every active obstacle's variables, the same names in both FMUs."""
    params = {"obstacle_count": len(obstacles)}
    for i, circle in enumerate(obstacles):
        params.update({name(i, c): v for c, v in zip(COMPONENTS, circle)})
    return params


def from_parameters(params):
    """The circles ``[(x, y, r)]`` that FMU parameters ``params`` describe (missing values NaN)."""
    return [tuple(float(params.get(name(i, c), math.nan)) for c in COMPONENTS)
            for i in range(int(params.get("obstacle_count", 0)))]


def pair_clearances(xs, obstacles, l1=1.0, l2=1.0, relative=False):
    """Clearance ``d - r`` [m] of each (circle, link) pair, link 1 first per circle, for states xs
    (n x 4, or one state): an n x 2 len(obstacles) array."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    phi1 = xs[:, 0]
    phi2 = xs[:, 0] + xs[:, 2] if relative else xs[:, 2]
    e1 = np.stack([np.cos(phi1), np.sin(phi1)], axis=1)
    e2 = np.stack([np.cos(phi2), np.sin(phi2)], axis=1)
    elbow = l1 * e1
    out = []
    for cx, cy, r in obstacles:
        c = np.array([cx, cy])
        for p, e, length in ((np.zeros_like(elbow), e1, l1), (elbow, e2, l2)):
            s = np.clip(np.sum((c - p) * e, axis=1), 0.0, length)
            out.append(np.linalg.norm(p + s[:, None] * e - c, axis=1) - r)
    return np.stack(out, axis=1) if out else np.zeros((xs.shape[0], 0))


def clearance(xs, obstacles, l1=1.0, l2=1.0, relative=False):
    """Whole-body clearance ``d - r`` [m] (both links, all circles; +inf without any) per state."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    if not obstacles:
        return np.full(xs.shape[0], np.inf)
    return pair_clearances(xs, obstacles, l1, l2, relative).min(axis=1)
