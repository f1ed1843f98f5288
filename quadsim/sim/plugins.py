"""What a plug-in controller sees during a flight, and how its failures are told.

StateView and ReferenceView are views of MuJoCo's arrays and of the loop's reference buffer
(quadsim.control.protocol's State and Reference); a plug-in that raises on its first update is
a ControllerError (nothing flew), later it ends its flight with status error (ControllerRaised);
its own exit (sys.exit, a KeyboardInterrupt it raises) too, a real Ctrl-C passes on.
Shared by the plain loop (quadsim.sim.loop) and the profiled loop (quadsim.sim.profiled),
which the commander flies.
"""

from __future__ import annotations

import mujoco
import numpy as np

from quadsim.control.layout import (ANGULAR_VELOCITY, POSITION, QUATERNION, REF_ACCELERATION, REF_COLUMNS, REF_JERK,
                                    REF_POSITION, REF_SNAP, REF_VELOCITY, REF_YAW, REF_YAW_RATE, VELOCITY)
from quadsim.errors import ControllerError, describe, interruption, user_failure


class StateView:
    """What a plug-in controller reads (quadsim.control.protocol.State): views of MuJoCo's
    arrays, so they hold the current step's values during update() and change after it."""

    __slots__ = ("position", "velocity", "quaternion", "angular_velocity", "rotor_thrusts")

    def __init__(self, data: mujoco.MjData):
        self.position, self.quaternion = data.qpos[POSITION], data.qpos[QUATERNION]
        self.velocity, self.angular_velocity = data.qvel[VELOCITY], data.qvel[ANGULAR_VELOCITY]
        self.rotor_thrusts = data.act  # the vehicle's actuators are the model's only ones (Simulator checks)


class ReferenceView:
    """The reference row of the current step (quadsim.control.protocol.Reference), as views
    of one buffer the loop refills each step."""

    __slots__ = ("row", "position", "velocity", "acceleration", "jerk", "snap", "_mv")

    def __init__(self):
        self.row = np.zeros(REF_COLUMNS)
        self._mv = memoryview(self.row)
        r = self.row
        self.position, self.velocity, self.acceleration = r[REF_POSITION], r[REF_VELOCITY], r[REF_ACCELERATION]
        self.jerk, self.snap = r[REF_JERK], r[REF_SNAP]

    @property
    def yaw(self) -> float:
        return self._mv[REF_YAW]

    @property
    def yaw_rate(self) -> float:
        return self._mv[REF_YAW_RATE]


class ControllerRaised(ControllerError):
    """A plug-in controller's update (or its command) raised in flight; the cause is chained."""


def controller_failed(controller, k: int, e: BaseException) -> BaseException:
    """What a plug-in's exception at step k becomes: at the first step a plug-in error (nothing
    flew yet), later the end of its flight (status error). Its own exit (sys.exit, a
    KeyboardInterrupt it raises: quadsim.errors.user_exit) is such an error too; a real
    interruption is returned as it is, to pass on."""
    if not user_failure(e):
        return interruption(e)
    if k == 0:  # quadsim's own words on the command as they are, the plug-in's exception with its line
        said = str(e) if isinstance(e, ControllerError) else describe(e)
        return ControllerError(f"controller {type(controller).__name__}: {said} on its first update")
    return ControllerRaised()
