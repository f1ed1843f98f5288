"""Controller plug-ins: `--controller NAME | FILE.py:Class | module:Class` resolved to a class,
built as Class(vehicle), and checked once on a hover state before anything flies.

Built-in names resolve lazily by import path, so a name whose module is not in this copy of
quadsim says so instead of failing at import. "se3" is the simulator's own fast path (None).
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from quadsim.atomic import check_input
from quadsim.errors import ControllerError, describe, pass_interruption

DEFAULT = "se3"
BUILTINS = {"se3": None, "mellinger": "quadsim.control.mellinger:Mellinger", "pid": "quadsim.control.pid:PID"}


def is_builtin_se3(controller) -> bool:
    return controller is None or (isinstance(controller, str) and controller.strip() == DEFAULT)


def controller_label(controller) -> str:
    """How results name a controller: its spec, or its class's name ("se3" for the built-in)."""
    if is_builtin_se3(controller):
        return DEFAULT
    if isinstance(controller, str):
        return controller.strip()
    cls = controller if isinstance(controller, type) else type(controller)
    return cls.__name__


def controller_limits(controller):
    """The `feasibility_limits` a controller declares (quadsim.control.protocol), read from its
    class or instance without building it, or None (the built-in se3, or no declaration).
    ControllerError for a spec that names no class (as controller_class)."""
    from quadsim.planning.feasibility import FeasibilityLimits

    if is_builtin_se3(controller):
        return None
    found = controller_class(controller) if isinstance(controller, str) else controller
    try:
        limits = getattr(found, "feasibility_limits", None)
    except BaseException as e:  # a property or metaclass of the plug-in's that raises or exits
        pass_interruption(e)
        raise ControllerError(f"controller '{controller_label(controller)}': reading its feasibility_limits raised "
                              f"{describe(e)}") from None
    if limits is not None and not isinstance(limits, FeasibilityLimits):
        raise ControllerError(f"controller '{controller_label(controller)}': feasibility_limits must be a "
                              f"quadsim.planning.feasibility.FeasibilityLimits (or absent), not "
                              f"{type(limits).__name__}")
    return limits


def controller_class(spec: str):
    """The class a spec names: a built-in name, 'FILE.py:Class' or 'module:Class'."""
    text = spec.strip()
    if ":" not in text:
        if text not in BUILTINS:
            near = difflib.get_close_matches(text, BUILTINS, n=1)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise ControllerError(f"controller '{spec}' is not a built-in{hint}; use one of "
                                  f"{', '.join(BUILTINS)}, or FILE.py:Class or module:Class")
        if BUILTINS[text] is None:
            raise ControllerError(f"controller '{spec}' is the simulator's built-in; pass None or 'se3' "
                                  "to Simulator, not its class")
        module_name, _, name = BUILTINS[text].partition(":")
        if importlib.util.find_spec(module_name) is None:
            raise ControllerError(f"controller '{spec}' is not available in this version of quadsim "
                                  f"({module_name} is missing)")
        return getattr(_import(module_name, spec), name)
    where, _, name = text.rpartition(":")
    if not where or not name.isidentifier():
        raise ControllerError(f"controller '{spec}': expected FILE.py:Class or module:Class")
    if where.endswith(".py"):
        module = _load_file(Path(where), spec)
    else:
        try:
            found = importlib.util.find_spec(where)
        except (ImportError, ValueError):
            found = None
        if found is None:
            raise ControllerError(f"controller '{spec}': no module named '{where}' (a file must end in .py)")
        module = _import(where, spec)
    if not hasattr(module, name):
        defined = [n for n, v in vars(module).items()
                   if isinstance(v, type) and v.__module__ == module.__name__ and not n.startswith("_")]
        lower = {n.lower(): n for n in defined}
        near = difflib.get_close_matches(name.lower(), lower, n=1)
        hint = f"did you mean '{lower[near[0]]}'?" if near else f"it defines {', '.join(defined) or 'no classes'}"
        raise ControllerError(f"controller '{spec}': {where} has no '{name}'; {hint}")
    return getattr(module, name)


def _import(module_name: str, spec: str):
    try:
        return importlib.import_module(module_name)
    except BaseException as e:
        pass_interruption(e)
        raise ControllerError(f"controller '{spec}': importing {module_name} raised {describe(e)}") from None


def _load_file(path: Path, spec: str):
    check_input(path, lambda message: ControllerError(f"controller '{spec}': {message}"))
    name = f"quadsim_plugin_{abs(hash(str(path.resolve())))}"
    if name in sys.modules:  # loaded once a process, as an import is (checked, then flown)
        return sys.modules[name]
    module_spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(module_spec)
    sys.modules[name] = module  # dataclasses and pickling look the module up by name
    try:
        module_spec.loader.exec_module(module)
    except BaseException as e:
        del sys.modules[name]
        pass_interruption(e)
        raise ControllerError(f"controller '{spec}': running {path} raised {describe(e)}") from None
    return module


def _is_controller(obj) -> bool:
    return callable(getattr(obj, "reset", None)) and callable(getattr(obj, "update", None))


def build_controller(controller, vehicle):
    """None for the built-in se3 (None or "se3"); else a controller instance from a spec
    string, a class (built as Class(vehicle)) or an instance (used as it is)."""
    if is_builtin_se3(controller):
        return None
    label = controller if isinstance(controller, str) else getattr(controller, "__name__", type(controller).__name__)
    cls = controller_class(controller) if isinstance(controller, str) else controller
    if isinstance(cls, type):
        if not _is_controller(cls):
            raise ControllerError(f"controller '{label}' is not a controller: it needs reset() and "
                                  "update(t, state, reference) methods (quadsim.control.Controller)")
        try:
            instance = cls(vehicle)
        except BaseException as e:
            pass_interruption(e)
            raise ControllerError(f"controller '{label}': building it as {cls.__name__}(vehicle) raised "
                                  f"{describe(e)}") from None
    else:
        instance = cls
    if not _is_controller(instance):
        raise ControllerError(f"controller '{label}' is not a controller: it needs reset() and "
                              "update(t, state, reference) methods (quadsim.control.Controller)")
    return instance


def reset_controller(controller, label: str | None = None) -> None:
    """controller.reset() before a flight; what it raises, or a sys.exit in it, is a
    ControllerError naming the controller (`label`, else its class) and the line."""
    try:
        controller.reset()
    except BaseException as e:
        pass_interruption(e)
        raise ControllerError(f"controller '{label or type(controller).__name__}': its reset() raised "
                              f"{describe(e)}") from None


def check_controller(controller, vehicle, position=(0.0, 0.0, 1.0)) -> None:
    """Build `controller` (as build_controller) and ask it for one command hovering at rest
    at `position`: ControllerError if that fails or the command is unusable, so that a bad
    plug-in stops before anything is planned or flown."""
    from quadsim.control.actuation import Actuation

    instance = build_controller(controller, vehicle)
    if instance is None:
        return
    label = controller if isinstance(controller, str) else type(instance).__name__
    zeros = np.zeros(3)
    state = SimpleNamespace(position=np.array(position, float), velocity=zeros.copy(),
                            quaternion=np.array([1.0, 0.0, 0.0, 0.0]), angular_velocity=zeros.copy(),
                            rotor_thrusts=np.full(len(vehicle.thrust_max), vehicle.hover_thrust))
    reference = SimpleNamespace(position=np.array(position, float), velocity=zeros.copy(),
                                acceleration=zeros.copy(), jerk=zeros.copy(), snap=zeros.copy(),
                                yaw=0.0, yaw_rate=0.0)
    reset_controller(instance, label)
    try:
        command = instance.update(0.0, state, reference)
    except BaseException as e:
        pass_interruption(e)
        raise ControllerError(f"controller '{label}': its first update raised {describe(e)}") from None
    try:
        Actuation(vehicle)(command, state)
    except ControllerError as e:
        raise ControllerError(f"controller '{label}': {e}") from None
