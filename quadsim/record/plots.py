"""The report's figures as PNGs (matplotlib, the `plot` extra): the step response (its Fig. 1),
the waypoint response (Fig. 2), a map flight in 3D with its tracking errors (Fig. 3), and two
flights of one reference against time (Fig. 4, real against simulated).

Each function draws on its own Figure (no pyplot state, no display needed) and writes the
PNG atomically, so a failed draw leaves no file behind; an existing file that is not a PNG is
left alone unless `force` (quadsim.atomic.check_target).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from quadsim.atomic import FileKind, replaced_atomically
from quadsim.errors import QuadsimError
from quadsim.sim.experiments import SETTLING_BAND, StepMetrics, first_reaching, step_progress
from quadsim.sim.flightlog import Flight

PNG = FileKind("a PNG image", magic=b"\x89PNG\r\n\x1a\n")  # what every plot is; another file is not replaced
AXIS_NAMES = "xyz"
FLOWN, REFERENCE, MARK = "tab:blue", "black", "tab:red"
DPI = 100
LEAD = 0.5  # s of hover shown before a step
MIN_SPAN = 0.1  # m, the least height of a position panel


def require_matplotlib(purpose: str) -> None:
    """Raise QuadsimError, one line with the pip command, when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise QuadsimError(f"{purpose} needs matplotlib, which is not installed: "
                           "pip install 'quadsim[plot]'") from None


def _figure(size):
    require_matplotlib("plotting")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | Path, force: bool) -> Path:
    path = Path(path)
    with replaced_atomically(path, kind=PNG, force=force) as tmp, open(tmp, "wb") as f:
        fig.savefig(f, format="png", dpi=DPI)
    return path


def _axis_panels(fig, log, t):
    """Three stacked panels, x, y, z: flown position and its reference against time `t` (s)."""
    axes = fig.subplots(3, 1, sharex=True)
    for i, ax in enumerate(axes):
        ax.plot(t, log.desired_position[:, i], color=REFERENCE, ls="--", lw=1, label="reference")
        ax.plot(t, log.position[:, i], color=FLOWN, lw=1.5, label="flown")
        lo, hi = min(log.position[:, i].min(), log.desired_position[:, i].min()), \
            max(log.position[:, i].max(), log.desired_position[:, i].max())
        if hi - lo < MIN_SPAN:  # an axis that holds still shows as still, not as float noise
            mid = (lo + hi) / 2
            ax.set_ylim(mid - MIN_SPAN / 2, mid + MIN_SPAN / 2)
        ax.set_ylabel(f"{AXIS_NAMES[i]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best")
    return axes


def plot_step_response(flight: Flight, metrics: StepMetrics, start, target, step_time: float,
                       path: str | Path, force: bool = False) -> Path:
    """Fig. 1: each axis's position against its reference, time from the step (s), and on the
    stepped axis, measured from where the response starts to where it settles (StepMetrics),
    the 10-90% rise, the overshoot peak, the settled value with its 2% band and the settling
    time. start, target: (3,) m commanded; the step happens at `step_time` s of the flight."""
    start, target = np.asarray(start, float), np.asarray(target, float)
    log = flight.log
    t = log.time - step_time
    fig = _figure((8, 7))
    axes = _axis_panels(fig, log, t)
    i = int(np.argmax(np.abs(target - start)))
    after = t >= 0
    ax = axes[i]
    if np.isfinite(metrics.rise_time):
        progress = step_progress(log.position[after], start, target)
        p0 = progress[0]
        level = lambda fraction: start[i] + (p0 + fraction * metrics.settled) * (target[i] - start[i])  # noqa: E731
        response = (progress - p0) / metrics.settled
        t10, t90 = first_reaching(t[after], response, 0.1), first_reaching(t[after], response, 0.9)
        ax.axvspan(t10, t90, color=MARK, alpha=0.12, label=f"rise 10-90%: {metrics.rise_time:.3f} s")
        for fraction in (0.1, 0.9):
            ax.axhline(level(fraction), color=MARK, ls=":", lw=0.8)
        if metrics.overshoot > 0:
            peak = int(np.argmax(response))
            ax.plot(t[after][peak], log.position[after][peak, i], "v", color=MARK,
                    label=f"peak: overshoot {metrics.overshoot:.1%}")
        else:
            ax.plot([], [], " ", label="no overshoot")
        ax.axhspan(level(1 - SETTLING_BAND), level(1 + SETTLING_BAND), color="tab:green", alpha=0.15,
                   label=f"settled value, {SETTLING_BAND:.0%} band")
        if np.isfinite(metrics.settling_time):
            ax.axvline(metrics.settling_time, color="tab:green", lw=1.2,
                       label=f"settled: {metrics.settling_time:.3f} s")
    else:
        ax.plot([], [], " ", label="no response to measure")
    ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlim(-LEAD, t[-1])
    axes[-1].set_xlabel("time from the step (s)")
    fig.suptitle(f"{AXIS_NAMES[i]} step of {target[i] - start[i]:g} m: damping {metrics.damping_ratio:.2f}, "
                 f"steady-state error {metrics.steady_state_error * 1000:.1f} mm ({flight.status})")
    return _save(fig, path, force)


def plot_waypoint_response(flight: Flight, metrics: list[StepMetrics], points, dwell: float,
                           path: str | Path, force: bool = False) -> Path:
    """Fig. 2: x, y and z against their setpoints over the whole sequence, a dotted line where
    each setpoint begins and a dot where each step settled. points: (K, 3) m; dwell: s each."""
    points = np.asarray(points, float)
    log = flight.log
    fig = _figure((9, 7))
    axes = _axis_panels(fig, log, log.time)
    for k, m in enumerate(metrics, start=1):
        began = k * dwell
        moved = np.abs(points[k] - points[k - 1]) > 0
        for i, ax in enumerate(axes):
            ax.axvline(began, color="grey", ls=":", lw=0.8)
            if moved[i] and np.isfinite(m.settling_time):
                ax.plot(began + m.settling_time, points[k, i], "o", color="tab:green", ms=5,
                        label="settled (2%)" if k == 1 else None)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"waypoint response: {len(points)} setpoints, {dwell:g} s each ({flight.status})")
    return _save(fig, path, force)


def _box_faces(extents) -> list:
    """The six faces of an axis-aligned box [xmin, xmax, ymin, ymax, zmin, zmax], as quads."""
    x0, x1, y0, y1, z0, z1 = extents
    c = np.array([[x, y, z] for z in (z0, z1) for y in (y0, y1) for x in (x0, x1)])
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    return [c[list(q)] for q in quads]


def plot_flight(result, path: str | Path, force: bool = False) -> Path:
    """Fig. 3 for one map flight (a FlightResult): the map's blocks, the waypoints, the planned
    and the flown paths in 3D, beside the position and velocity tracking errors against time."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    world, plan, log = result.world, result.plan, result.flight.log
    fig = _figure((13, 7))
    grid = fig.add_gridspec(2, 2, width_ratios=(1.4, 1))
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    for extents, color in zip(world.blocks, world.colors):
        ax3.add_collection3d(Poly3DCollection(_box_faces(extents), facecolor=(*color, 0.25),
                                              edgecolor=(*color, 0.6), linewidth=0.5))
    planned = plan.trajectory.sample(np.linspace(0.0, plan.trajectory.duration, 400)).position
    ax3.plot(*planned.T, color=REFERENCE, ls="--", lw=1, label="planned trajectory")
    ax3.plot(*log.position.T, color=FLOWN, lw=1.5, label="flown path")
    ax3.scatter(*plan.waypoints.T, color=MARK, s=14, depthshade=False, label="waypoints")
    lo, hi = world.lower, world.bounds[1::2]
    ax3.set(xlim=(lo[0], hi[0]), ylim=(lo[1], hi[1]), zlim=(lo[2], hi[2]),
            xlabel="x (m)", ylabel="y (m)", zlabel="z (m)")
    ax3.set_box_aspect(hi - lo)
    ax3.legend(loc="upper left", fontsize=8)
    ax3.set_title(f"{world.name}: {result.flight.status}, {result.metrics.flight_time:.2f} s")
    for row, (actual, desired, unit, name) in enumerate((
            (log.position, log.desired_position, "m", "position"),
            (log.velocity, log.desired_velocity, "m/s", "velocity"))):
        ax = fig.add_subplot(grid[row, 1])
        for i in range(3):
            ax.plot(log.time, actual[:, i] - desired[:, i], lw=1, label=AXIS_NAMES[i])
        ax.set(ylabel=f"{name} error ({unit})", xlabel="time (s)" if row else None)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8, ncol=3)
    return _save(fig, path, force)


def plot_two_flights(time, first, second, reference, labels: tuple[str, str], title: str,
                     path: str | Path, force: bool = False) -> Path:
    """Fig. 4: x, y and z of two flights of one reference against `time` (N,) s, `first` and
    `second` (N, 3) m on that clock, `reference` (N, 3) m or None, and below them second - first."""
    fig = _figure((9, 8))
    axes = fig.subplots(4, 1, sharex=True)
    for i, ax in enumerate(axes[:3]):
        if reference is not None:
            ax.plot(time, reference[:, i], color=REFERENCE, ls="--", lw=1, label="reference")
        ax.plot(time, first[:, i], color=FLOWN, lw=1.5, label=labels[0])
        ax.plot(time, second[:, i], color="tab:orange", lw=1.2, label=labels[1])
        ax.set_ylabel(f"{AXIS_NAMES[i]} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="best", fontsize=8)
    for i in range(3):
        axes[3].plot(time, second[:, i] - first[:, i], lw=1, label=AXIS_NAMES[i])
    axes[3].set(ylabel="difference (m)", xlabel="time (s)")
    axes[3].grid(alpha=0.3)
    axes[3].legend(loc="best", fontsize=8, ncol=3)
    fig.suptitle(title)
    return _save(fig, path, force)
