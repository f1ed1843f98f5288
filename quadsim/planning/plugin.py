"""User planners: a function `(world, start, goal, speed) -> waypoints or Trajectory`, named by a
spec `FILE.py:function` or `module:function` (what `--planner` takes besides the built-in names).

The function gets the World, the start and goal ((3,) m) and the requested speed (m/s), and
returns either waypoints ((N, 3) m, N >= 2, from start to goal; quadsim times them, solves the
minimum-snap trajectory and slows it to what the vehicle can fly) or an object with the
`quadsim.planning.trajectory.Trajectory` protocol (`duration`, `sample(t)`), flown as it is.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from quadsim.atomic import check_input
from quadsim.errors import QuadsimError, UserCodeError, describe, pass_interruption

PlannerFunction = Callable[..., object]


def is_spec(text: str) -> bool:
    """Whether `text` names a user planner (it holds a ':')."""
    return ":" in text


def load_planner(spec: str) -> PlannerFunction:
    """The function that `spec` ('path/to/file.py:function' or 'package.module:function') names.
    Raises QuadsimError, naming the spec and the fix, when the file, module or function is missing
    or importing the file raises."""
    where, _, name = spec.rpartition(":")
    if not where or not name:
        raise QuadsimError(f"--planner {spec}: a user planner is FILE.py:function or module:function")
    if where.endswith(".py"):
        path = Path(where)
        check_input(path, lambda message: QuadsimError(f"--planner {spec}: {message}"))
        module_name = f"quadsim_user_planner_{abs(hash(str(path.resolve())))}"
        module = sys.modules.get(module_name)
        if module is None:
            loader_spec = importlib.util.spec_from_file_location(module_name, path)
            module = importlib.util.module_from_spec(loader_spec)
            try:
                loader_spec.loader.exec_module(module)
            except BaseException as e:
                pass_interruption(e)
                raise UserCodeError(f"--planner {spec}: importing {where} raised {describe(e)}") from None
            sys.modules[module_name] = module
    else:
        try:
            module = importlib.import_module(where)
        except ImportError as e:
            raise QuadsimError(f"--planner {spec}: cannot import module '{where}' ({e})") from None
        except BaseException as e:
            pass_interruption(e)
            raise UserCodeError(f"--planner {spec}: importing module '{where}' raised {describe(e)}") from None
    function = getattr(module, name, None)
    if not callable(function):
        known = sorted(k for k, v in vars(module).items() if callable(v) and not k.startswith("_")
                       and getattr(v, "__module__", None) == module.__name__)
        raise QuadsimError(f"--planner {spec}: {where} has no function '{name}'"
                           + (f" (it defines {', '.join(known)})" if known else ""))
    return function


def user_waypoints_or_trajectory(function: PlannerFunction, label: str, world, speed: float):
    """Call the user planner; return ("waypoints", (N, 3) array) or ("trajectory", obj).
    Raises QuadsimError when it returns anything else, UserCodeError when it raises or exits.
    A trajectory of the user's own class comes back as a UserTrajectory."""
    try:
        out = function(world, world.start.copy(), world.goal.copy(), speed)
    except BaseException as e:
        pass_interruption(e)
        raise UserCodeError(f"--planner {label}: the function raised {describe(e, skip=1)}") from None
    if hasattr(out, "duration") and hasattr(out, "sample") and not isinstance(out, np.ndarray):
        duration = getattr(out, "duration")
        if not (isinstance(duration, (int, float)) and np.isfinite(duration) and duration > 0):
            raise QuadsimError(f"--planner {label}: the returned trajectory's duration must be a "
                               f"positive number of seconds, got {duration!r}")
        return "trajectory", out if type(out).__module__.startswith("quadsim.") else UserTrajectory(out, label)
    try:
        points = np.asarray(out, dtype=float)
    except (TypeError, ValueError):
        points = None
    if points is None or points.ndim != 2 or points.shape[1] != 3 or len(points) < 2 \
            or not np.all(np.isfinite(points)):
        shape = getattr(points, "shape", None) if points is not None else type(out).__name__
        raise QuadsimError(f"--planner {label}: the function must return waypoints, an (N, 3) array of "
                           f"finite metres with N >= 2, or a quadsim.planning.trajectory.Trajectory; it returned "
                           f"{shape}")
    return "waypoints", points


class UserTrajectory:
    """A user planner's own Trajectory object, its duration read once and its sample() calls
    guarded: what it raises, or a sys.exit in it, is a UserCodeError naming the planner and
    the line (quadsim samples it to check, fly and record the plan). `trajectory`: the object."""

    def __init__(self, trajectory, label: str):
        self.trajectory, self.label, self.duration = trajectory, label, float(trajectory.duration)

    def sample(self, t):
        try:
            return self.trajectory.sample(t)
        except BaseException as e:
            pass_interruption(e)
            raise UserCodeError(f"--planner {self.label}: the trajectory's sample() raised {describe(e)}") from None
