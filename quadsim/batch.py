"""Many independent flights stepped together: `fly_batch(flights, trajectories) -> [Flight]`.

A sweep's flights share nothing but the code that runs them, so they are stepped side by side:
one control step of every flight still in the air is one pass of numpy over arrays with a
flight axis (termination checks, the SE(3) controller, the mixer), then one call of MuJoCo's
native rollout (`mujoco.rollout`), which steps each flight's own state in C without returning
to Python. Each flight ends on its own, exactly as `Simulator.run` would end it, and the
logs are those of `Simulator.run`, bit for bit (tests/test_batch.py):

- the reference table is `Simulator.reference_table` of each flight;
- engine "numpy": the controller and mixer below are the scalar control law
  (quadsim.control.se3.se3_wrench, quadsim.control.mixer.mix) rewritten over arrays with the
  same IEEE operations in the same order (no reductions, no fused multiply-add, cos/sin of
  the yaw reference from `math`), so each flight's numbers are the scalar ones; the mixer's
  saturated case, rare, calls the scalar `Mixer.thrusts` per flight. Engine "numba" (the
  `fast` extra) loops Simulator's own compiled control step over the flights instead;
- the rollout restores each flight's full physics state (time, qpos, qvel, act) before its
  step, so stepping a saved state is stepping the MjData it came from;
- contacts: the batch model is the Simulator's scene plus one contact sensor that counts
  every contact (the `ncon` that `Simulator.run` reads), and the geom named in a collision
  message is found from the same state with `mj_forward`.

One exception to bit identity, with physics substeps (a physics timestep shorter than the
control period) only: the rollout starts each control step's constraint solver from zero
acceleration where `Simulator.run` starts it from the last substep's; the two agree to the
solver's tolerance, and only while the vehicle touches something inside a control step
without ending the flight.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from quadsim.control.se3 import INTEGRAL_LIMIT, THRUST_HEADROOM, controller_constants
from quadsim.flightlog import RAN_TO_END, Flight, Status, end_message
from quadsim.jit import numba_available
from quadsim.scene import build_spec
from quadsim.sim import SimConfig, Simulator, flight_log
from quadsim.trajectory import Trajectory
from quadsim.world import World

ENGINES = ("auto", "numpy", "numba")
CHUNK = 256  # control steps of reference rows gathered, and of log rows buffered, at once
CONTACT_SENSOR = "quadsim_batch_contacts"
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value
# Columns of a log row: qpos (7), qvel (6), act (4), command u1 Mx My Mz (4), rotor commands (4).
_QPOS, _QVEL, _ACT, _CMD, _ROTOR, _NCOL = 0, 7, 13, 17, 21, 25
# Rows of the per-flight constants matrix (see _constants); triples are x, y, z rows in order.
_K_NAMES = ("m", "g", "jx", "jy", "jz", "kpx", "kpy", "kpz", "kdx", "kdy", "kdz", "kix", "kiy", "kiz",
            "nkrx", "nkry", "nkrz", "kwx", "kwy", "kwz", "fmax", "integral", "dt",
            "xlo", "ylo", "zlo", "xhi", "yhi", "zhi", "v2max", "w2max", "gx", "gy", "gz", "tol2", "slow2",
            "lo", "hi") + tuple(f"mix{r}{c}" for c in range(4) for r in range(4))
_K = {name: i for i, name in enumerate(_K_NAMES)}


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during `fly_batch`; `flights` holds every flight up to that moment, in order
    (the ones still flying end "interrupted by the user")."""

    def __init__(self, flights: list[Flight]):
        super().__init__("batch interrupted by the user")
        self.flights = flights


@dataclass
class _Scene:
    """A Simulator's scene compiled once more with the contact-counting sensor."""

    simulator: Simulator
    model: mujoco.MjModel
    contact_adr: int
    scratch: mujoco.MjData
    geom_names: list[str]
    quad_geoms: frozenset[int]


def _scene(simulator: Simulator) -> _Scene:
    cfg = simulator.config
    spec = build_spec(simulator.world, timestep=cfg.physics_timestep)
    sensor = spec.add_sensor(name=CONTACT_SENSOR, type=mujoco.mjtSensor.mjSENS_CONTACT)
    # No matching criteria: every contact counts, as data.ncon does; data "found" = the count.
    sensor.intprm = [1 << mujoco.mjtConDataField.mjCONDATA_FOUND.value, 0, 1]
    model = spec.compile()
    ref = simulator.model
    for attr in ("nq", "nv", "na", "nu", "ngeom", "nbody"):
        if getattr(model, attr) != getattr(ref, attr) or model.opt.timestep != ref.opt.timestep:
            raise ValueError(f"the batch scene of {simulator.world.name} differs from the "
                             f"Simulator's ({attr}); fly_batch needs a Simulator built by "
                             f"Simulator(world, config)")
    vehicle = simulator.vehicle
    if list(vehicle.actuator_ids) != list(range(model.nu)):
        raise ValueError("the vehicle's actuators must be the model's only actuators")
    names = [model.geom(i).name for i in range(model.ngeom)]
    quad = frozenset(i for i in range(model.ngeom) if model.geom_bodyid[i] == vehicle.body_id)
    return _Scene(simulator, model, int(model.sensor(CONTACT_SENSOR).adr[0]), mujoco.MjData(model),
                  names, quad)


@dataclass
class _Flight:
    """One flight's fixed inputs and its growing log."""

    scene: _Scene
    times: np.ndarray
    table: np.ndarray
    stop_at_goal: bool
    k_goal: int
    state0: np.ndarray
    contacts0: float
    log: np.ndarray  # (N, _NCOL)


def _prepare(scene: _Scene, trajectory: Trajectory, stop_at_goal: bool) -> _Flight:
    sim, cfg, model = scene.simulator, scene.simulator.config, scene.model
    times, table = sim.reference_table(trajectory)
    d = scene.scratch
    sim.start_hovering(model, d, table)
    state0 = np.empty(mujoco.mj_stateSize(model, _FULL))
    mujoco.mj_getState(model, d, state0, _FULL)
    n = len(table)
    k_goal = int(math.ceil(trajectory.duration / cfg.control_dt)) if stop_at_goal else n
    return _Flight(scene, times, table, stop_at_goal, k_goal, state0,
                   float(d.sensordata[scene.contact_adr]), np.empty((n, _NCOL)))


def _constants(f: _Flight) -> list[float]:
    """The column of the constants matrix for one flight, in _K_NAMES order, with the float
    conversions of the controller's and the mixer's constants and of Simulator.run's limits.
    nkr is -k_rot: the scalar law's `-krx * erx` is (-krx) * erx."""
    sim = f.scene.simulator
    cfg, v, g = sim.config, sim.vehicle, sim.config.gains
    xlo, xhi, ylo, yhi, zlo, zhi = sim.world.bounds.tolist()
    inv = np.linalg.inv(v.allocation_matrix())  # as Mixer: rotor thrusts = inv @ [u1, Mx, My, Mz]
    return [float(v.mass), float(v.gravity), *map(float, v.inertia),
            *g.kp, *g.kd, *g.ki, *(-k for k in g.k_rot), *g.k_rate,
            THRUST_HEADROOM * float(v.thrust_max.sum()), float(any(g.ki)), cfg.control_dt,
            xlo, ylo, zlo, xhi, yhi, zhi, cfg.max_speed**2, cfg.max_body_rate**2,
            *f.table[-1, 0:3].tolist(), cfg.goal_tolerance**2, cfg.goal_speed**2,
            float(v.thrust_min.max()), float(v.thrust_max.min()),
            *[float(inv[r, c]) for c in range(4) for r in range(4)]]


def fly_batch(flights: Sequence[Simulator | World], trajectories: Sequence[Trajectory],
              config: SimConfig | None = None, stop_at_goal: bool | Sequence[bool] = True,
              threads: int = 0, engine: str = "auto") -> list[Flight]:
    """Fly `trajectories[i]` with `flights[i]` for every i, all stepped together; return the
    Flights in order, each equal to `Simulator(...).run(trajectories[i], stop_at_goal)`.

    flights: Simulators (each with its own world and config) or Worlds (flown with `config`,
        default SimConfig()); flights may differ in world, gains, rates and length. The same
        Simulator or World object may appear many times: its scene is compiled once.
    stop_at_goal: one bool for all flights or one per flight (see Simulator.run).
    threads: 0 steps every flight on the calling thread (one core); n > 1 lets MuJoCo's
        rollout spread each step's physics over n threads (the numpy part stays on one).
    engine: "numpy" runs the controller and mixer as numpy over the flight axis; "numba"
        runs Simulator's compiled control step over the flights in one call (the `fast`
        extra; its fixed cost a step is ~1/3 of numpy's, which matters when few flights are
        left); "auto" picks numba when it is installed. Both give the same flights.
    A KeyboardInterrupt raises BatchInterrupted carrying the flights so far.
    """
    flights, trajectories = list(flights), list(trajectories)
    if len(flights) != len(trajectories):
        raise ValueError(f"fly_batch needs one trajectory per flight: got {len(flights)} flights "
                         f"and {len(trajectories)} trajectories")
    if isinstance(stop_at_goal, (bool, np.bool_)):
        stops = [bool(stop_at_goal)] * len(flights)
    else:
        stops = [bool(s) for s in stop_at_goal]
        if len(stops) != len(flights):
            raise ValueError(f"stop_at_goal: expected one bool or {len(flights)}, got {len(stops)}")
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 0:
        raise ValueError(f"threads must be a non-negative integer, got {threads!r}")
    if engine not in ENGINES:
        raise ValueError(f"engine must be one of {ENGINES}, got {engine!r}")
    if engine == "auto":
        engine = "numba" if numba_available() else "numpy"
    elif engine == "numba" and not numba_available():
        raise ImportError("engine 'numba' needs numba: pip install 'quadsim[fast]'")
    if config is not None and not isinstance(config, SimConfig):
        raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
    scenes: dict[int, _Scene] = {}
    prepared = []
    for item, trajectory, stop in zip(flights, trajectories, stops):
        key = id(item)
        if key not in scenes:
            if isinstance(item, Simulator):
                sim = item
            elif isinstance(item, World):
                sim = Simulator(item, config if config is not None else SimConfig())
            else:
                raise TypeError(f"fly_batch flies Simulators or Worlds, got {type(item).__name__}")
            scenes[key] = _scene(sim)
        prepared.append(_prepare(scenes[key], trajectory, stop))
    if not prepared:
        return []
    return _Batch(prepared, threads, engine == "numba").run()


class _Rows:
    """Named views of the rows of the constants matrix (one attribute lookup per use)."""

    def __init__(self, k: np.ndarray):
        I = _K
        self.m, self.g, self.fmax, self.dt = k[I["m"]], k[I["g"]], k[I["fmax"]], k[I["dt"]]
        self.j = k[I["jx"]:I["jx"] + 3]
        self.jx, self.jy, self.jz = self.j
        self.kp, self.kd, self.ki = k[I["kpx"]:I["kpx"] + 3], k[I["kdx"]:I["kdx"] + 3], k[I["kix"]:I["kix"] + 3]
        self.nkr, self.kw = k[I["nkrx"]:I["nkrx"] + 3], k[I["kwx"]:I["kwx"] + 3]
        self.integral = k[I["integral"]] != 0.0
        self.any_integral = bool(self.integral.any())
        self.lo3, self.hi3 = k[I["xlo"]:I["xlo"] + 3], k[I["xhi"]:I["xhi"] + 3]
        self.v2max, self.w2max = k[I["v2max"]], k[I["w2max"]]
        self.goal3, self.tol2, self.slow2 = k[I["gx"]:I["gx"] + 3], k[I["tol2"]], k[I["slow2"]]
        self.lo, self.hi = k[I["lo"]], k[I["hi"]]
        m0 = I["mix00"]
        self.mix = k[m0:m0 + 4], k[m0 + 4:m0 + 8], k[m0 + 8:m0 + 12], k[m0 + 12:m0 + 16]


class _Batch:
    """The lock-step loop over the flights still in the air (the "active" set).

    Arrays with a flight axis hold only the active flights, in the order of `self.ids`
    (sorted by scene, so that each scene's flights are one contiguous slice, stepped by one
    rollout call in place); they are cut down, never reordered, when flights end. Per-flight
    constants are the rows of `self.k` (see _K_NAMES), named by `self.c`; state is
    `self.state` (active, nstate), MuJoCo's mjSTATE_FULLPHYSICS [time, qpos, qvel, act]."""

    def __init__(self, flights: list[_Flight], threads: int, compiled: bool = False):
        self.flights = flights
        self.compiled = compiled
        self.results: list[Flight | None] = [None] * len(flights)
        self.scenes = list({id(f.scene): f.scene for f in flights}.values())
        scene_index = np.array([self.scenes.index(f.scene) for f in flights])
        self.ids = np.argsort(scene_index, kind="stable")
        self.scene_of = scene_index[self.ids]
        self.k = np.array([_constants(flights[i]) for i in self.ids.tolist()]).T.copy()
        self.k_goal = np.array([flights[i].k_goal for i in self.ids.tolist()])
        self.n_rows = np.array([len(flights[i].table) for i in self.ids.tolist()])
        self.state = np.stack([flights[i].state0 for i in self.ids.tolist()])
        self.contacts = np.array([flights[i].contacts0 for i in self.ids.tolist()])
        self.integral = np.zeros((3, len(flights)))
        self.pre_state = self.state  # the state each flight's last physics substep started from
        # One pool for the batch; with threads=0 the rollout runs on this thread.
        self.rollout = mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0)
        self.datas = {id(s): [mujoco.MjData(s.model) for _ in range(max(threads, 1))] for s in self.scenes}
        self.ref = np.zeros((CHUNK, 16, len(flights)))
        self.buf = np.empty((CHUNK, _NCOL, len(flights)))
        if compiled:  # the compiled control step's inputs, one row a flight
            self.kernel = _compiled_batch_step()
            sims = [flights[i].scene.simulator for i in self.ids.tolist()]
            self.cc = np.array([controller_constants(s.vehicle, s.config.gains, s.config.control_dt) for s in sims])
            self.mc = np.array([s.mixer.constants for s in sims])
            self.integral_rows = np.zeros((len(flights), 3))
            self.ref_rows = np.zeros((len(flights), CHUNK, 14))
            self.out = np.empty((8, len(flights)))
        self.k0 = 0
        self._regroup()

    # -- the loop -----------------------------------------------------------------------
    def run(self) -> list[Flight]:
        k = 0
        try:
            while len(self.ids):
                if k % CHUNK == 0:
                    self._flush(k)
                    self._gather(k)
                x = np.ascontiguousarray(self.state.T)  # (nstate, active): rows are contiguous
                if self._check(k, x):
                    if not len(self.ids):
                        break
                    x = np.ascontiguousarray(self.state.T)
                j = k - self.k0
                if self.compiled:
                    out = self.out
                    self.kernel(self.cc, self.integral_rows, self.mc, self.state, self.ref_rows, j,
                                np.empty((len(self.ids), 4)), out)
                    u, rotor = out[0:4], out[4:8]
                else:
                    u = self._control(x, self.ref[j])
                    rotor = self._mix(u)
                buf = self.buf[j]
                buf[_QPOS:_CMD] = x[1:18]
                buf[_CMD:_ROTOR] = u
                buf[_ROTOR:_NCOL] = rotor
                self._step(rotor)
                k += 1
        except KeyboardInterrupt:
            self._interrupt(k)
        return self.results

    # -- reference rows and log rows, CHUNK steps at a time -----------------------------
    def _gather(self, k0: int) -> None:
        """ref: (CHUNK, 16, active), the reference rows k0.. (the 14 columns the controller
        reads, then cos and sin of the yaw reference, from `math` as the scalar law takes them)."""
        ref = self.ref
        for col, i in enumerate(self.ids.tolist()):
            rows = self.flights[i].table[k0:k0 + CHUNK]
            n = len(rows)
            if not n:
                continue
            if self.compiled:
                self.ref_rows[col, :n] = rows
                continue
            ref[:n, :14, col] = rows
            psi = rows[:, 12]
            if np.all(psi == psi[0]):
                ref[:n, 14, col], ref[:n, 15, col] = math.cos(psi[0]), math.sin(psi[0])
            else:
                ref[:n, 14, col] = [math.cos(p) for p in psi.tolist()]
                ref[:n, 15, col] = [math.sin(p) for p in psi.tolist()]
        self.k0 = k0

    def _flush(self, k: int, cols=None) -> None:
        """Copy the buffered log rows k0..k-1 of the active flights (or of `cols`) to their logs."""
        n = k - self.k0
        if n <= 0:
            return
        for col in (range(len(self.ids)) if cols is None else cols):
            self.flights[self.ids[col]].log[self.k0:k] = self.buf[:n, :, col]

    # -- termination: Simulator.run's checks, in its order ------------------------------
    def _check(self, k: int, x: np.ndarray) -> bool:
        """End the flights that Simulator.run would end before step k; True if any ended."""
        c = self.c
        p = x[1:4]
        inside = ((c.lo3 <= p) & (p <= c.hi3)).all(axis=0)
        sq = x[8:14] * x[8:14]
        v2 = sq[0] + sq[1] + sq[2]
        w2 = sq[3] + sq[4] + sq[5]
        stop = (self.contacts > 0) | ~inside | ~((v2 < c.v2max) & (w2 < c.w2max))
        goal = None
        if k >= self.k_goal_min:
            d = p - c.goal3
            d *= d
            goal = (self.k_goal <= k) & (d[0] + d[1] + d[2] < c.tol2) & (v2 < c.slow2)
            stop |= goal
        if k >= self.n_rows_min:
            stop |= self.n_rows <= k
        if not stop.any():
            return False
        self._end(k, np.flatnonzero(stop), x, inside, v2, w2)
        return True

    def _end(self, k: int, cols: np.ndarray, x: np.ndarray, inside, v2, w2) -> None:
        self._flush(k, cols)
        for col in cols.tolist():
            f = self.flights[self.ids[col]]
            cfg = f.scene.simulator.config
            dt = cfg.control_dt
            position = x[1:4, col].tolist()
            collided = None
            if k >= len(f.table):  # the reference and its settle time are over
                d, v = x[1:4, col] - self.c.goal3[:, col], x[8:11, col]
                if not f.stop_at_goal and d @ d < self.c.tol2[col] and v @ v < self.c.slow2[col]:
                    status, message = Status.REACHED_GOAL, RAN_TO_END
                else:
                    status = Status.TIMEOUT
                    message = end_message(status, len(f.table) * dt, settle_time=cfg.settle_time)
            elif self.contacts[col] > 0:
                status, collided = Status.COLLISION, self._collision_geom(f, col)
                message = end_message(status, k * dt, position, collided=collided)
            elif not inside[col]:
                finite = all(map(math.isfinite, x[1:8, col].tolist()))
                status = Status.DIVERGED if not finite else Status.OUT_OF_BOUNDS
                message = end_message(status, k * dt, position)
            elif not (v2[col] < self.c.v2max[col] and w2[col] < self.c.w2max[col]):
                status = Status.DIVERGED
                message = end_message(status, k * dt, speed=math.sqrt(v2[col]), body_rate=math.sqrt(w2[col]))
            else:
                status = Status.REACHED_GOAL
                message = end_message(status, k * dt)
            self.results[self.ids[col]] = _flight(f, k, status, message, collided, k * dt, x[1:4, col].copy())
        self._keep(np.setdiff1d(np.arange(len(self.ids)), cols))

    def _collision_geom(self, f: _Flight, col: int) -> str:
        """The first non-vehicle geom among the contacts of the flight's last physics substep,
        recomputed from the state that substep started from (collisions depend on it alone)."""
        scene = f.scene
        d = scene.scratch
        mujoco.mj_setState(scene.model, d, self.pre_state[col], _FULL)
        mujoco.mj_forward(scene.model, d)
        for contact in d.contact[: d.ncon]:
            for g in (contact.geom1, contact.geom2):
                if g not in scene.quad_geoms:
                    return scene.geom_names[g]
        return "vehicle"

    def _interrupt(self, k: int) -> None:
        self._flush(k)
        for i in self.ids.tolist():
            f = self.flights[i]
            dt = f.scene.simulator.config.control_dt
            self.results[i] = _flight(f, k, Status.TIMEOUT, f"interrupted by the user at t={k * dt:.3f} s", None,
                                      k * dt, None)
        raise BatchInterrupted(self.results)

    def _keep(self, cols: np.ndarray) -> None:
        """Cut every array with a flight axis down to the active flights `cols`."""
        self.ids, self.scene_of = self.ids[cols], self.scene_of[cols]
        self.k = np.ascontiguousarray(self.k[:, cols])
        self.k_goal, self.n_rows = self.k_goal[cols], self.n_rows[cols]
        self.state = np.ascontiguousarray(self.state[cols])
        self.pre_state = np.ascontiguousarray(self.pre_state[cols])
        self.contacts = self.contacts[cols]
        self.integral = np.ascontiguousarray(self.integral[:, cols])
        self.ref = np.ascontiguousarray(self.ref[:, :, cols])
        self.buf = np.ascontiguousarray(self.buf[:, :, cols])
        if self.compiled:
            self.cc, self.mc = self.cc[cols], self.mc[cols]
            self.integral_rows, self.ref_rows = self.integral_rows[cols], self.ref_rows[cols]
            self.out = np.empty((8, len(cols)))
        self._regroup()

    # -- the controller: se3 law over the flight axis, the scalar operations in their order --
    def _control(self, x: np.ndarray, r: np.ndarray) -> np.ndarray:
        """(4, active) [u1, Mx, My, Mz] for the states x and reference rows r (16, active)."""
        c = self.c
        m = c.m
        qw, qx, qy, qz = x[4], x[5], x[6], x[7]
        w = x[11:14]
        ep = x[1:4] - r[0:3]
        f = r[6:9] - c.kd * (x[8:11] - r[3:6])
        f -= c.kp * ep
        f[2] += c.g
        if c.any_integral:
            acc = np.minimum(np.maximum(self.integral + ep * c.dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
            self.integral = np.where(c.integral, acc, self.integral)
            f = np.where(c.integral, f - c.ki * self.integral, f)
        f *= m
        fx, fy, fz = f

        qxx, qyy, qzz = x[5:8] * x[5:8]
        qxy, qxz, qyz = qx * qy, qx * qz, qy * qz
        qwx, qwy, qwz = qw * x[5:8]
        r11 = 1.0 - 2.0 * (qyy + qzz)
        r21 = 2.0 * (qxy + qwz)
        r31 = 2.0 * (qxz - qwy)
        r12 = 2.0 * (qxy - qwz)
        r22 = 1.0 - 2.0 * (qxx + qzz)
        r32 = 2.0 * (qyz + qwx)
        r13 = 2.0 * (qxz + qwy)
        r23 = 2.0 * (qyz - qwx)
        r33 = 1.0 - 2.0 * (qxx + qyy)

        ff = f * f
        norm = np.sqrt(ff[0] + ff[1] + ff[2])
        f_max = c.fmax
        saturated = norm > f_max
        if saturated.any():  # keep the vertical demand, cut the horizontal
            top = saturated & ((fz >= f_max) | (fz <= -f_max))
            cut = saturated & ~top
            with np.errstate(divide="ignore", invalid="ignore"):  # lanes not cut may divide by 0
                h = np.sqrt((f_max * f_max - fz * fz) / (fx * fx + fy * fy))
                fx = np.where(top, 0.0, np.where(cut, fx * h, fx))
                fy = np.where(top, 0.0, np.where(cut, fy * h, fy))
            fz = np.where(top, np.minimum(np.maximum(fz, -f_max), f_max), fz)
            norm = np.where(saturated, f_max, norm)
            f = np.stack([fx, fy, fz])
        u1 = fx * r13 + fy * r23 + fz * r33
        thrusting = norm > 1e-9
        if thrusting.all():
            b3 = f / norm
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                b3 = np.where(thrusting, f / norm, np.array([[0.0], [0.0], [1.0]]))
            norm = np.where(thrusting, norm, 1e-9)
        b3x, b3y, b3z = b3
        cos, sin = r[14], r[15]
        b2 = np.empty_like(b3)
        np.multiply(-b3z, sin, out=b2[0])
        np.multiply(b3z, cos, out=b2[1])
        np.subtract(b3x * sin, b3y * cos, out=b2[2])
        bb = b2 * b2
        n2 = np.sqrt(bb[0] + bb[1] + bb[2])
        across = n2 > 1e-9
        if across.all():
            b2 /= n2
        else:  # thrust horizontal along the heading: as se3_wrench, b2 = (-sin, cos, 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                b2 = np.where(across, b2 / n2, np.stack([-sin, cos, np.zeros_like(cos)]))
        b2x, b2y, b2z = b2
        b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x

        e_r = np.empty_like(b3)
        np.subtract(b3x * r12 + b3y * r22 + b3z * r32, b2x * r13 + b2y * r23 + b2z * r33, out=e_r[0])
        np.subtract(b1x * r13 + b1y * r23 + b1z * r33, b3x * r11 + b3y * r21 + b3z * r31, out=e_r[1])
        np.subtract(b2x * r11 + b2y * r21 + b2z * r31, b1x * r12 + b1y * r22 + b1z * r32, out=e_r[2])
        e_r *= 0.5

        jerk = r[9:12]
        bj = b3 * jerk
        hv = (m / norm) * (jerk - (bj[0] + bj[1] + bj[2]) * b3)
        hx, hy, hz = hv
        w_d = np.empty_like(b3)
        np.negative(hx * b2x + hy * b2y + hz * b2z, out=w_d[0])
        np.add(hx * b1x + hy * b1y, hz * b1z, out=w_d[1])
        np.multiply(r[13], b3z, out=w_d[2])

        wx, wy, wz = w
        hwx, hwy, hwz = c.j * w
        out = np.empty((4, len(u1)))
        out[0] = u1
        moments = out[1:4]
        np.multiply(c.nkr, e_r, out=moments)
        moments -= c.kw * (w - w_d)
        moments *= c.j
        moments[0] += wy * hwz - wz * hwy
        moments[1] += wz * hwx - wx * hwz
        moments[2] += wx * hwy - wy * hwx
        return out

    # -- the mixer: Mixer.thrusts over the flight axis ----------------------------------
    def _mix(self, u: np.ndarray) -> np.ndarray:
        """(4, active) rotor thrusts, N; saturated flights (rare) go through the scalar mixer."""
        c = self.c
        m0, m1, m2, m3 = c.mix
        u1, mx, my, mz = u
        rotor = m0 * u1
        rotor += m1 * mx
        rotor += m2 * my
        rotor += m3 * mz
        ok = ((c.lo <= rotor) & (rotor <= c.hi)).all(axis=0)
        if not ok.all():
            for col in np.flatnonzero(~ok).tolist():
                mixer = self.flights[self.ids[col]].scene.simulator.mixer
                rotor[:, col] = mixer.thrusts(*u[:, col].tolist())
        return rotor

    # -- physics: one rollout call per scene, in place on its slice ---------------------
    def _regroup(self) -> None:
        """Named constant rows, gates, and per scene: its slice, substeps and buffers."""
        self.c = _Rows(self.k)
        self.k_goal_min = int(self.k_goal.min()) if len(self.ids) else 0
        self.n_rows_min = int(self.n_rows.min()) if len(self.ids) else 0
        self.groups = []
        nstate = self.state.shape[1]
        for s_index, scene in enumerate(self.scenes):
            cols = np.flatnonzero(self.scene_of == s_index)
            if not len(cols):
                continue
            a, b = int(cols[0]), int(cols[-1]) + 1
            n, nstep = b - a, scene.simulator.substeps
            self.groups.append((a, b, [scene.model] * n, self.datas[id(scene)], nstep, scene.contact_adr,
                                np.empty((n, nstep, nstate)), np.empty((n, nstep, scene.model.nsensordata))))

    def _step(self, rotor: np.ndarray) -> None:
        control = np.ascontiguousarray(rotor.T)  # (active, 4)
        state0, state, pre = self.state, np.empty_like(self.state), None
        for a, b, models, datas, nstep, adr, out, sens in self.groups:
            if nstep == 1:
                ctrl = control[a:b, None, :]
            else:
                ctrl = np.ascontiguousarray(np.broadcast_to(control[a:b, None, :], (b - a, nstep, 4)))
                if pre is None:
                    pre = state0.copy()
            self.rollout.rollout(models, datas, state0[a:b], ctrl, skip_checks=True, nstep=nstep,
                                 state=out, sensordata=sens)
            state[a:b] = out[:, -1]
            self.contacts[a:b] = sens[:, -1, adr]
            if nstep > 1:
                pre[a:b] = out[:, -2]
        self.pre_state = state0 if pre is None else pre
        self.state = state


@functools.cache
def _compiled_batch_step():
    """Simulator's compiled control step (quadsim.sim.compiled_control_step: the same
    controller and mixer code as the python engine) looped over the flights in one call:
    kernel(c (A, nc), integral (A, 3), mc (A, nm), state (A, nstate), ref (A, CHUNK, 14), j,
    ctrl (A, 4), out (8, A)) writes [u1, Mx, My, Mz, f1..f4] of flight i into out[:, i]."""
    import numba

    from quadsim.sim import compiled_control_step

    step = compiled_control_step()

    @numba.njit(nogil=True)
    def kernel(c, integral, mc, state, ref, j, ctrl, out):
        for i in range(state.shape[0]):
            r = step(c[i], integral[i], mc[i], state[i, 1:8], state[i, 8:14], ref[i], j, ctrl[i])
            for q in range(8):
                out[q, i] = r[q]

    return kernel


def _flight(f: _Flight, n: int, status: Status, message: str, collided: str | None,
            end_time: float, end_position: np.ndarray | None) -> Flight:
    """The Flight of `f` after `n` logged control steps, built as Simulator.run builds it;
    end_position: (3,) m, the state that ended it (None: the last logged one)."""
    sim, log, table = f.scene.simulator, f.log[:n], f.table
    log = flight_log(f.times, table, log[:, _QPOS:_QVEL].copy(), log[:, _QVEL:_ACT].copy(),
                     log[:, _CMD:_NCOL].copy(), log[:, _ACT:_CMD].copy(), sim.vehicle)
    if end_position is None:
        end_position = log.position[-1] if n else np.asarray(table[0, 0:3])
    f.log = None  # the FlightLog holds the rows now
    return Flight(status, message, end_time, end_position, collided, log)
