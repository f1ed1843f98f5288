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
  saturated case, rare, calls the scalar `Mixer.thrusts` per flight. A step of it is some 70
  numpy calls, ~50 us however few flights are left, so with SCALAR_FLIGHTS or fewer left
  the scalar law itself flies them one by one (~3.5 us a flight). Engine "numba" (the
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

from quadsim.control.mixer import mix
from quadsim.control.se3 import INTEGRAL_LIMIT, THRUST_HEADROOM, controller_constants, se3_wrench
from quadsim.flightlog import RAN_TO_END, Flight, Status, end_message
from quadsim.jit import numba_available
from quadsim.scene import build_spec, geom_obstacle
from quadsim.sim import SimConfig, Simulator, flight_log
from quadsim.trajectory import Trajectory
from quadsim.world import World

ENGINES = ("auto", "numpy", "numba")
CHUNK = 256  # control steps of reference rows gathered, and of log rows buffered, at once
SCALAR_FLIGHTS = 12  # engine numpy: at most this many flights left, the scalar law flies them one by one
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


def _rotation_terms() -> tuple[np.ndarray, np.ndarray]:
    """Where _control finds the entries of R's columns c2 c3 c1 c2, in se3_wrench's arithmetic:
    R[i, j] = 2 (a + b), or 1 - 2 (a + b) on the diagonal, a and b products of quaternion
    components (b maybe negated). The indices are into [q_a q_b for a, b in wxyz^2, then their
    negatives]; returns the (2, 12) indices of a and b and the (12, 1) diagonal mask."""
    entries = {"11": "yy+zz", "21": "xy+wz", "31": "xz-wy", "12": "xy-wz", "22": "xx+zz",
               "32": "yz+wx", "13": "xz+wy", "23": "yz-wx", "33": "xx+yy"}
    product = {a + b: 4 * "wxyz".index(a) + "wxyz".index(b) for a in "wxyz" for b in "wxyz"}
    order = [f"{i}{j}" for j in (2, 3, 1, 2) for i in (1, 2, 3)]
    a = [product[entries[e][0:2]] for e in order]
    b = [product[entries[e][3:5]] + (16 if entries[e][2] == "-" else 0) for e in order]
    return np.array([a, b]), np.array([[e[0] == e[1]] for e in order])


_R_TERMS, _R_DIAGONAL = _rotation_terms()
_W5 = np.array([11, 12, 13, 11, 12])  # the state rows of the body rate as x y z x y


def _all(mask: np.ndarray) -> bool:
    """mask.all() in a third of its time (one C call; ndarray.all goes through Python)."""
    return np.count_nonzero(mask) == mask.size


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
    names = [geom_obstacle(model.geom(i).name) for i in range(model.ngeom)]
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
    mc = sim.mixer.constants  # the inverse allocation matrix row by row, the rotor thrust range, ...
    return [float(v.mass), float(v.gravity), *map(float, v.inertia),
            *g.kp, *g.kd, *g.ki, *(-k for k in g.k_rot), *g.k_rate,
            THRUST_HEADROOM * float(v.thrust_max.sum()), float(any(g.ki)), cfg.control_dt,
            xlo, ylo, zlo, xhi, yhi, zhi, cfg.max_speed**2, cfg.max_body_rate**2,
            *f.table[-1, 0:3].tolist(), cfg.goal_tolerance**2, cfg.goal_speed**2,
            mc[16], mc[17], *[mc[4 * r + c] for c in range(4) for r in range(4)]]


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
    engine: "numpy" runs the controller and mixer as numpy over the flight axis (the
        scalar law per flight once few are left); "numba" runs Simulator's compiled control
        step over the flights in one call (the `fast` extra; ~0.4 us a flight against
        numpy's ~50 us a step); "auto" picks numba when it is installed. Both give the same
        flights.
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
        self.kp, self.kd, self.ki = k[I["kpx"]:I["kpx"] + 3], k[I["kdx"]:I["kdx"] + 3], k[I["kix"]:I["kix"] + 3]
        self.nkr, self.kw = k[I["nkrx"]:I["nkrx"] + 3], k[I["kwx"]:I["kwx"] + 3]
        self.integral = k[I["integral"]] != 0.0
        self.any_integral = bool(self.integral.any())
        self.lo3, self.hi3 = k[I["xlo"]:I["xlo"] + 3], k[I["xhi"]:I["xhi"] + 3]
        self.v2max, self.w2max = k[I["v2max"]], k[I["w2max"]]
        self.goal3, self.tol2, self.slow2 = k[I["gx"]:I["gx"] + 3], k[I["tol2"]], k[I["slow2"]]
        self.vw2max = k[I["v2max"]:I["v2max"] + 2]
        self.lo, self.hi = k[I["lo"]], k[I["hi"]]
        m0 = I["mix00"]
        self.mix = k[m0:m0 + 16].reshape(4, 4, -1)  # [wrench component, rotor, flight]
        self.j5 = np.concatenate((self.j, self.j[0:2]))  # jx jy jz jx jy: see _control's cross products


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
        sims = [flights[i].scene.simulator for i in self.ids.tolist()]
        self.laws = [(controller_constants(s.vehicle, s.config.gains, s.config.control_dt), s.mixer.constants)
                     for s in sims]  # the scalar law's constants, one pair a flight
        self.pre_state = self.state  # the state each flight's last physics substep started from
        # One pool for the batch; with threads=0 the rollout runs on this thread.
        self.rollout = mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0)
        self.datas = {id(s): [mujoco.MjData(s.model) for _ in range(max(threads, 1))] for s in self.scenes}
        self.ref = np.zeros((len(flights), CHUNK, 14 if compiled else 18))
        self.buf = np.empty((len(flights), CHUNK, _NCOL))  # log rows, flushed to the flights' logs
        if compiled:  # the compiled control step's inputs, one row a flight
            self.kernel = _compiled_batch_step()
            self.cc = np.array([c for c, _ in self.laws])
            self.mc = np.array([mc for _, mc in self.laws])
            self.integral_rows = np.zeros((len(flights), 3))
        self._regroup()
        self._gather(0)

    # -- the loop -----------------------------------------------------------------------
    def run(self) -> list[Flight]:
        k = 0
        try:
            while len(self.ids):
                if k - self.k0 == CHUNK:
                    self._flush(k)
                    self._gather(k)
                x = np.ascontiguousarray(self.state.T)  # (nstate, active): rows are contiguous
                if self._check(k, x):
                    if not len(self.ids):
                        break
                    x = np.ascontiguousarray(self.state.T)
                j = k - self.k0
                cmd = np.empty((8, len(self.ids)))  # u1, Mx, My, Mz, the rotor commands
                if self.compiled:
                    self.kernel(self.cc, self.integral_rows, self.mc, self.state, self.ref, j,
                                np.empty((len(self.ids), 4)), cmd)
                elif len(self.ids) > SCALAR_FLIGHTS:
                    self._control(x, np.ascontiguousarray(self.ref[:, j].T), cmd[0:4])
                    self._mix(cmd[0:4], cmd[4:8])
                else:
                    self._control_scalar(j, cmd)
                log = self.buf[:, j]
                log[:, _QPOS:_CMD] = self.state[:, 1:18]
                log[:, _CMD:_NCOL] = cmd.T
                self._step(cmd[4:8])
                k += 1
        except KeyboardInterrupt:
            self._interrupt(k)
        return self.results

    # -- reference rows and log rows, CHUNK steps at a time -----------------------------
    def _gather(self, k0: int) -> None:
        """ref: (active, CHUNK, 14 or 18), the reference rows k0.. of each flight (the 14
        columns the controller reads; engine numpy adds -sin, cos, sin, cos of the yaw
        reference, from `math` as the scalar law takes them, in the order _control uses them)."""
        ref = self.ref
        for col, i in enumerate(self.ids.tolist()):
            rows = self.flights[i].table[k0:k0 + CHUNK]
            n = len(rows)
            if not n:
                continue
            ref[col, :n, :14] = rows
            if self.compiled:
                continue
            psi = rows[:, 12]
            if np.all(psi == psi[0]):
                cos, sin = math.cos(psi[0]), math.sin(psi[0])
                ref[col, :n, 14:18] = -sin, cos, sin, cos
            else:
                cos, sin = (np.array(list(map(fn, psi.tolist()))) for fn in (math.cos, math.sin))
                ref[col, :n, 14:18] = np.stack([-sin, cos, sin, cos], axis=1)
        self.k0 = k0

    def _flush(self, k: int) -> None:
        """Copy the buffered log rows k0..k-1 of the active flights to their logs (of those
        still flying: a Ctrl-C inside _end finds some ended)."""
        n = k - self.k0
        for col, i in enumerate(self.ids.tolist()):
            if self.results[i] is None:
                self.flights[i].log[self.k0:k] = self.buf[col, :n]

    # -- termination: Simulator.run's checks, in its order ------------------------------
    def _check(self, k: int, x: np.ndarray) -> bool:
        """End the flights that Simulator.run would end before step k; True if any ended.
        The usual step ends none: it costs one reduction over all the checks (`flying`), the
        per-flight reasons are only worked out when some flight ends."""
        c = self.c
        p = x[1:4]
        sq = x[8:14] * x[8:14]
        vw2 = sq[0::3] + sq[1::3]  # v2, w2, summed as Simulator.run sums them
        vw2 += sq[2::3]
        flying = np.empty((9, len(self.ids)), dtype=bool)  # in bounds (6), slow enough (2), no contact (a count)
        np.less_equal(c.lo3, p, out=flying[0:3])
        np.less_equal(p, c.hi3, out=flying[3:6])
        np.less(vw2, c.vw2max, out=flying[6:8])
        np.less_equal(self.contacts, 0.0, out=flying[8])
        goal = None
        if k >= self.k_goal_min:
            d = p - c.goal3
            d *= d
            d2 = d[0] + d[1]
            d2 += d[2]
            goal = (self.k_goal <= k) & (d2 < c.tol2) & (vw2[0] < c.slow2)
        if _all(flying) and k < self.n_rows_min and (goal is None or not np.count_nonzero(goal)):
            return False
        stop = ~flying.all(axis=0)
        if goal is not None:
            stop |= goal
        if k >= self.n_rows_min:
            stop |= self.n_rows <= k
        self._end(k, np.flatnonzero(stop), x, flying[0:6].all(axis=0), vw2[0], vw2[1])
        return True

    def _end(self, k: int, cols: np.ndarray, x: np.ndarray, inside, v2, w2) -> None:
        self._flush(k)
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
            f.log = None  # its rows are the Flight's now; the buffer can go
        self._keep(k, np.setdiff1d(np.arange(len(self.ids)), cols))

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
            if self.results[i] is not None:  # ended in this step, before the Ctrl-C
                continue
            f = self.flights[i]
            dt = f.scene.simulator.config.control_dt
            self.results[i] = _flight(f, k, Status.TIMEOUT, f"interrupted by the user at t={k * dt:.3f} s", None,
                                      k * dt, None)
        raise BatchInterrupted(self.results)

    def _keep(self, k: int, cols: np.ndarray) -> None:
        """Cut every array with a flight axis down to the active flights `cols`, before step k,
        their log rows flushed: the buffers start again at k (cheaper than cutting them)."""
        self.k0 = k  # first: from here on, a Ctrl-C flushes nothing from the buffers being replaced
        self.ids, self.scene_of = self.ids[cols], self.scene_of[cols]
        self.k = np.ascontiguousarray(self.k[:, cols])
        self.k_goal, self.n_rows = self.k_goal[cols], self.n_rows[cols]
        self.state = np.ascontiguousarray(self.state[cols])
        self.pre_state = np.ascontiguousarray(self.pre_state[cols])
        self.contacts = self.contacts[cols]
        self.integral = np.ascontiguousarray(self.integral[:, cols])
        self.laws = [self.laws[col] for col in cols.tolist()]
        self.ref = np.zeros((len(cols), CHUNK, self.ref.shape[2]))
        self.buf = np.empty((len(cols), CHUNK, _NCOL))
        if self.compiled:
            self.cc, self.mc = self.cc[cols], self.mc[cols]
            self.integral_rows = self.integral_rows[cols]
        self._regroup()
        self._gather(k)

    # -- the controller: se3 law over the flight axis, the scalar operations in their order --
    def _control(self, x: np.ndarray, r: np.ndarray, out: np.ndarray) -> None:
        """Write [u1, Mx, My, Mz] (4, active) for the states x and reference rows r (18, active)
        into out. A step costs per numpy call, hardly per flight, so vectors are stacked to
        be computed together: one call does three components, or several vectors at once."""
        c = self.c
        n = x.shape[1]
        cf = np.empty((5, 3, n))  # the columns c2 c3 c1 c2 of R (c_i = R e_i, as e_R reads them), F
        f = cf[4]
        ep = x[1:4] - r[0:3]
        np.subtract(r[6:9], c.kd * (x[8:11] - r[3:6]), out=f)
        f -= c.kp * ep
        f[2] += c.g
        if c.any_integral:
            acc = np.minimum(np.maximum(self.integral + ep * c.dt, -INTEGRAL_LIMIT), INTEGRAL_LIMIT)
            self.integral = np.where(c.integral, acc, self.integral)
            f[:] = np.where(c.integral, f - c.ki * self.integral, f)
        f *= c.m

        # R from the products of quaternion components and their negatives (a - b is a + (-b)).
        q = x[4:8]
        qq = np.empty((2, 4, 4, n))
        np.multiply(q[:, None], q, out=qq[0])
        np.negative(qq[0], out=qq[1])
        terms = qq.reshape(32, n)[_R_TERMS]
        cols = cf[0:4].reshape(12, n)
        np.add(terms[0], terms[1], out=cols)
        cols *= 2.0
        np.subtract(1.0, cols, out=cols, where=_R_DIAGONAL)
        cols = cf[0:4]

        dots = f * cf[1::3]  # F . c3 (u1) and F . F
        u1_norm = dots[:, 0] + dots[:, 1]
        u1_norm += dots[:, 2]
        u1, norm = u1_norm[0], u1_norm[1]
        np.sqrt(norm, out=norm)
        f_max = c.fmax
        saturated = norm > f_max
        if np.count_nonzero(saturated):  # keep the vertical demand, cut the horizontal
            fx, fy, fz = f
            top = saturated & ((fz >= f_max) | (fz <= -f_max))
            cut = saturated & ~top
            with np.errstate(divide="ignore", invalid="ignore"):  # lanes not cut may divide by 0
                h = np.sqrt((f_max * f_max - fz * fz) / (fx * fx + fy * fy))
                fx = np.where(top, 0.0, np.where(cut, fx * h, fx))
                fy = np.where(top, 0.0, np.where(cut, fy * h, fy))
            fz = np.where(top, np.minimum(np.maximum(fz, -f_max), f_max), fz)
            norm = np.where(saturated, f_max, norm)
            f = np.stack([fx, fy, fz])
            fc = f * cols[1]
            u1 = fc[0] + fc[1]
            u1 += fc[2]
        out[0] = u1

        # The desired axes b3 b1 b2 b3 b1 (the order e_R reads them), each with components
        # x y z x y (the order a cross product reads them).
        b = np.empty((5, 5, n))
        b3, b1, b2 = b[0], b[1], b[2]
        thrusting = norm > 1e-9
        if _all(thrusting):
            np.divide(f, norm, out=b3[0:3])
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                b3[0:3] = np.where(thrusting, f / norm, np.array([[0.0], [0.0], [1.0]]))
            norm = np.where(thrusting, norm, 1e-9)
        b3[3:5] = b3[0:2]
        np.multiply(b3[2], r[14:16], out=b2[0:2])  # b2 = b3 x (cos, sin, 0); r[14:18] = -sin cos sin cos
        sc = b3[0:2] * r[16:18]
        np.subtract(sc[0], sc[1], out=b2[2])
        bb = b2[0:3] * b2[0:3]
        n2 = bb[0] + bb[1]
        n2 += bb[2]
        np.sqrt(n2, out=n2)
        across = n2 > 1e-9
        if _all(across):
            b2[0:3] /= n2
        else:  # thrust horizontal along the heading: as se3_wrench, b2 = (-sin, cos, 0)
            with np.errstate(divide="ignore", invalid="ignore"):
                b2[0:3] = np.where(across, b2[0:3] / n2, np.stack([r[14], r[15], np.zeros(n)]))
        b2[3:5] = b2[0:2]
        np.multiply(b2[1:4], b3[2:5], out=b1[0:3])
        b1[0:3] -= b2[2:5] * b3[1:4]
        b[3:5, 0:3] = b[0:2, 0:3]

        # h = m/|F| (jerk - (b3.jerk) b3)
        jerk = r[9:12]
        bj = b3[0:3] * jerk
        s = bj[0] + bj[1]
        s += bj[2]
        h = jerk - s * b3[0:3]
        h *= c.m / norm

        # Eight dot products: e_R = 1/2 ((b3.c2, b1.c3, b2.c1) - (b2.c3, b3.c1, b1.c2)), se3_wrench's
        # m21 m02 m10 - m12 m20 m01, and h.b2, h.b1 for w_d = (-h.b2, h.b1, psi_rate b3z).
        dots = np.empty((8, 3, n))
        np.multiply(b[0:3, 0:3], cols[0:3], out=dots[0:3])
        np.multiply(b[2:5, 0:3], cols[1:4], out=dots[3:6])
        np.multiply(h, b[2:0:-1, 0:3], out=dots[6:8])
        m = np.empty((9, n))  # the sums, then psi_rate b3z
        np.add(dots[:, 0], dots[:, 1], out=m[0:8])
        m[0:8] += dots[:, 2]
        np.multiply(r[13], b3[2], out=m[8])
        e_r = m[0:3] - m[3:6]
        e_r *= 0.5
        w = x[_W5]  # body rates as x y z x y
        e_w = np.empty((3, n))  # w - w_d; wx - (-h.b2) is wx + h.b2, exactly
        np.add(w[0], m[6], out=e_w[0])
        np.subtract(w[1:3], m[7:9], out=e_w[1:3])

        # J (-k_R e_R - k_w e_w) + w x J w
        jw = c.j5 * w
        moments = out[1:4]
        np.multiply(c.nkr, e_r, out=moments)
        moments -= c.kw * e_w
        moments *= c.j
        gyro = w[1:4] * jw[2:5]
        gyro -= w[2:5] * jw[1:4]
        moments += gyro

    def _control_scalar(self, j: int, cmd: np.ndarray) -> None:
        """Write cmd (8, active), the command and rotor commands of reference row j, with the
        scalar law itself (se3_wrench, mix) flight by flight: a few us a flight, where _control
        and _mix cost some 50 us a step however few flights are left."""
        out = []
        integrals = self.integral.T.tolist()
        for s, ref, (c, mc), integral in zip(self.state[:, 1:14].tolist(), self.ref[:, j, :14].tolist(),
                                             self.laws, integrals):
            u = se3_wrench(c, integral, s[0:7], s[7:13], ref)
            out.append(u + mix(mc, *u))
        if self.c.any_integral:
            self.integral[:] = np.array(integrals).T
        cmd[:] = np.array(out).T

    # -- the mixer: Mixer.thrusts over the flight axis ----------------------------------
    def _mix(self, u: np.ndarray, rotor: np.ndarray) -> None:
        """Write the (4, active) rotor thrusts, N, for the wrenches u into rotor; saturated
        flights (rare) go through the scalar mixer."""
        c = self.c
        terms = c.mix * u[:, None]  # [wrench component, rotor, flight]
        np.add(terms[0], terms[1], out=rotor)
        rotor += terms[2]
        rotor += terms[3]
        inside = (c.lo <= rotor) & (rotor <= c.hi)
        if not _all(inside):
            for col in np.flatnonzero(~inside.all(axis=0)).tolist():
                mixer = self.flights[self.ids[col]].scene.simulator.mixer
                rotor[:, col] = mixer.thrusts(*u[:, col].tolist())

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
            out = np.empty((n, nstep, nstate)) if nstep > 1 else None  # substeps: all of them
            self.groups.append((a, b, [scene.model] * n, self.datas[id(scene)], nstep, scene.contact_adr,
                                out, np.empty((n, nstep, scene.model.nsensordata))))

    def _step(self, rotor: np.ndarray) -> None:
        """Step every flight with the rotor commands (4, active); without substeps the rollout
        writes the new states straight into the rows of the new state array."""
        control = np.ascontiguousarray(rotor.T)  # (active, 4)
        state0, state, pre = self.state, np.empty_like(self.state), None
        for a, b, models, datas, nstep, adr, out, sens in self.groups:
            if nstep == 1:
                self.rollout.rollout(models, datas, state0[a:b], control[a:b, None], skip_checks=True, nstep=1,
                                     state=state[a:b, None], sensordata=sens)
            else:
                ctrl = np.ascontiguousarray(np.broadcast_to(control[a:b, None, :], (b - a, nstep, 4)))
                if pre is None:
                    pre = state0.copy()
                self.rollout.rollout(models, datas, state0[a:b], ctrl, skip_checks=True, nstep=nstep,
                                     state=out, sensordata=sens)
                state[a:b] = out[:, -1]
                pre[a:b] = out[:, -2]
            self.contacts[a:b] = sens[:, -1, adr]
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
    # A copy of the flown rows: the buffer is sized for the timeout, and a flight kept by the
    # caller should not hold the rows it never flew.
    sim, log, table = f.scene.simulator, f.log[:n].copy(), f.table
    log = flight_log(f.times, table, log[:, _QPOS:_QVEL], log[:, _QVEL:_ACT], log[:, _CMD:_NCOL],
                     log[:, _ACT:_CMD], sim.vehicle)
    if end_position is None:
        end_position = log.position[-1] if n else np.asarray(table[0, 0:3])
    return Flight(status, message, end_time, end_position, collided, log)
