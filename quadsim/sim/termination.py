"""How a flight ends, decided in one place for single and batched flights.

`termination` is plain float arithmetic that CPython runs and numba compiles into the flight
kernels (quadsim.sim.kernels), so every engine applies the same checks in the same order;
`outcome` turns its code into the Flight's status and message, and `collision_geom` names
what the vehicle hit.

A blown-up simulation ends as diverged on every path at no cost a step: `keep_blowups` turns
MuJoCo's auto-reset off, so a NaN, infinite or huge (> 1e10) acceleration, which MuJoCo
would answer by silently putting the vehicle back at the model's origin, stays in the state,
where `termination`'s finiteness and speed checks see it the next control step;
`blowup_warnings` then reads MuJoCo's own warnings (mjData.warning) for the message, and
`outcome` calls such a flight diverged whatever check ended it (a position of 1e301 m is
outside the bounds too).
"""

from __future__ import annotations

import math

import mujoco

from quadsim.control.layout import pack
from quadsim.sim.flightlog import RAN_TO_END, Status, end_message
from quadsim.world.scene import geom_obstacle

# The tuple `termination` reads, in the order it unpacks it.
LIMITS = ("xlo", "xhi", "ylo", "yhi", "zlo", "zhi", "v2max", "w2max", "gx", "gy", "gz", "tol2", "slow2",
          "k_goal", "k_end")

FLYING, COLLISION, OUT_OF_BOUNDS, NOT_FINITE, TOO_FAST, AT_GOAL, TIMED_OUT = range(7)

_WARNING = mujoco.mjtWarning
# MuJoCo's warnings that the state blew up (a non-finite or huge qpos, qvel, qacc or ctrl),
# and the singular inertia that can lead to one (said with them, never alone: it changes no state).
BLOWUPS = (_WARNING.mjWARN_BADQPOS, _WARNING.mjWARN_BADQVEL, _WARNING.mjWARN_BADQACC, _WARNING.mjWARN_BADCTRL)
_SAID_WITH = (_WARNING.mjWARN_INERTIA, *BLOWUPS)


def keep_blowups(model: mujoco.MjModel) -> None:
    """MuJoCo's auto-reset off for `model`: a blown-up state stays (see the module docstring)."""
    model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET


def blowup_warnings(data: mujoco.MjData) -> str:
    """What MuJoCo warned since data's last reset, when it says the state blew up ('' if not):
    'MuJoCo: Nan, Inf or huge value in QACC at DOF 0. The simulation is unstable.' and the
    like, one sentence a warning."""
    number, info = data.warning.number, data.warning.lastinfo
    if not any(number[w] for w in BLOWUPS):
        return ""
    return "MuJoCo: " + " ".join(mujoco.mju_warningText(w, int(info[w])) for w in _SAID_WITH if number[w])


def clear_warnings(data: mujoco.MjData) -> None:
    """Forget data's warnings (a data shared by several vehicles, once one's were told)."""
    data.warning.number[:] = 0
    data.warning.lastinfo[:] = 0


def limits(config, bounds, goal, k_goal: int, k_end: int) -> tuple[float, ...]:
    """The tuple `termination` reads (LIMITS): the world's bounds (6,) m, the
    speed limits, the goal (3,) m and its tolerances, the first step the goal counts (k_goal)
    and the step at which the reference and its settle time are over (k_end >= k_goal).
    The two step counts stay ints: CPython compares the int step k with an int several times
    faster than with a float (the compiled kernels read them from a float array all the same)."""
    if not k_goal <= k_end:
        raise ValueError(f"the goal must count from a step no later than the end: k_goal {k_goal} > k_end {k_end}")
    xlo, xhi, ylo, yhi, zlo, zhi = map(float, bounds)
    gx, gy, gz = map(float, goal)
    lim = pack(LIMITS, xlo=xlo, xhi=xhi, ylo=ylo, yhi=yhi, zlo=zlo, zhi=zhi,
               v2max=config.max_speed**2, w2max=config.max_body_rate**2, gx=gx, gy=gy, gz=gz,
               tol2=config.goal_tolerance**2, slow2=config.goal_speed**2, k_goal=k_goal, k_end=k_end)
    return tuple(int(v) if name in ("k_goal", "k_end") else v for name, v in zip(LIMITS, lim))


def termination(lim, k, ncon, qpos, qvel):
    """The code of how the flight ends before control step k (FLYING: it goes on), from the
    state qpos (7,) and qvel (6,) and MuJoCo's contact count. In order: any contact, outside
    the bounds (NOT_FINITE when the state is not finite), too fast, at the goal (from k_goal
    on), and at k_end the end of the reference: AT_GOAL if settled there, else TIMED_OUT.
    qpos and qvel: sequences of floats (CPython: tuples or lists; numba: arrays)."""
    (xlo, xhi, ylo, yhi, zlo, zhi, v2max, w2max, gx, gy, gz, tol2, slow2, k_goal, k_end) = lim
    if ncon:
        return COLLISION
    x, y, z, _, _, _, _ = qpos
    # The flying case first, nested: CPython runs it every step, ~15 ns less than negated tests.
    if xlo <= x <= xhi and ylo <= y <= yhi and zlo <= z <= zhi:
        vx, vy, vz, wx, wy, wz = qvel
        v2, w2 = vx * vx + vy * vy + vz * vz, wx * wx + wy * wy + wz * wz
        if v2 < v2max and w2 < w2max:
            if k < k_goal:  # k_goal <= k_end (limits): one comparison a step until the goal counts
                return FLYING
            dx, dy, dz = x - gx, y - gy, z - gz
            if dx * dx + dy * dy + dz * dz < tol2 and v2 < slow2:
                return AT_GOAL
            return TIMED_OUT if k >= k_end else FLYING
        return TOO_FAST  # a NaN speed fails the comparison too
    for v in qpos:  # outside the bounds, or a NaN position
        if not math.isfinite(v):
            return NOT_FINITE
    return OUT_OF_BOUNDS


def outcome(code: int, k: int, config, qpos, qvel, collided: str | None, stop_at_goal: bool, *,
            blowup: str = "", goal=None) -> tuple[Status, str]:
    """(status, message) of a flight that `termination` ended with `code` before step k.
    blowup: blowup_warnings' text, which makes it diverged whatever the code; goal: (3,) m,
    for a timeout's distance from it."""
    t = k * config.control_dt
    if blowup:
        return Status.DIVERGED, end_message(Status.DIVERGED, t, qpos, cause=blowup)
    if code == COLLISION:
        return Status.COLLISION, end_message(Status.COLLISION, t, qpos, collided=collided)
    if code == OUT_OF_BOUNDS:
        return Status.OUT_OF_BOUNDS, end_message(Status.OUT_OF_BOUNDS, t, qpos)
    if code == NOT_FINITE:
        return Status.DIVERGED, end_message(Status.DIVERGED, t, qpos)
    if code == TOO_FAST:
        v, w = math.hypot(*qvel[0:3]), math.hypot(*qvel[3:6])
        return Status.DIVERGED, end_message(Status.DIVERGED, t, speed=v, body_rate=w)
    if code == AT_GOAL:
        return Status.REACHED_GOAL, end_message(Status.REACHED_GOAL, t) if stop_at_goal else RAN_TO_END
    return Status.TIMEOUT, end_message(Status.TIMEOUT, t, qpos, settle_time=config.settle_time, goal=goal,
                                       tolerance=config.goal_tolerance)


class Contacts:
    """The vehicle's geoms of a model, to name the obstacle a contact touched."""

    def __init__(self, model: mujoco.MjModel, body_id: int):
        self.names = [geom_obstacle(model.geom(i).name) for i in range(model.ngeom)]
        self.vehicle = frozenset(i for i in range(model.ngeom) if model.geom_bodyid[i] == body_id)

    def collided_with(self, data: mujoco.MjData) -> str:
        """The first geom not the vehicle's among data's contacts ("vehicle" if none is)."""
        for c in data.contact[: data.ncon]:
            for g in (c.geom1, c.geom2):
                if g not in self.vehicle:
                    return self.names[g]
        return "vehicle"


def failure_limits(config, bounds) -> tuple[float, ...]:
    """Limits under which `termination(lim, 0, ...)` ends a flight only on a failure (contact,
    out of bounds, not finite, too fast): for loops that keep their own clock and goals (the
    Gymnasium environments, the commander). With k = 0 and k_goal = k_end = 1, the goal and
    end-of-reference checks never fire."""
    return limits(config, bounds, (0.0, 0.0, 0.0), 1, 1)
