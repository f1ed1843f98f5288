"""Many independent flights stepped together: `fly_batch(flights, trajectories) -> [Flight]`.

A sweep's flights share nothing but the code that runs them, so with the compiled flight
step they are stepped side by side: one control step of every flight still in the air is one
call of the kernel Simulator.run's numba engine calls (quadsim.sim.kernels: termination,
SE(3) law, mixer, log row), looped over the flights, then one call of MuJoCo's native rollout
(`mujoco.rollout`), which steps each flight's own state in C without returning to Python.
Each flight ends on its own, exactly as `Simulator.run` would end it, and the logs are those
of `Simulator.run`, bit for bit (tests/test_batch.py):

- the reference table and termination limits are `Simulator`'s of each flight;
- the rollout restores each flight's full physics state (time, qpos, qvel, act) before its
  step, so stepping a saved state is stepping the MjData it came from;
- contacts: the batch model is the Simulator's scene plus one contact sensor that counts
  every contact (the `ncon` that `Simulator.run` reads), and the geom named in a collision
  message is found from the same state with `mj_forward`.

Engine "python", and flights of a plug-in controller, are flown one by one by Simulator.run:
side by side, the per-flight work in CPython costs what it costs alone (benchmarks/README.md).

One exception to bit identity, with physics substeps (a physics timestep shorter than the
control period) only: the rollout starts each control step's constraint solver from zero
acceleration where `Simulator.run` starts it from the last substep's; the two agree to the
solver's tolerance, and only while the vehicle touches something inside a control step
without ending the flight.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import mujoco.rollout
import numpy as np

from quadsim.control.se3 import controller_constants
from quadsim.flightlog import Flight, Status
from quadsim.jit import resolve_engine
from quadsim.layout import REF_COLUMNS
from quadsim.scene import build_spec
from quadsim.sim.config import SimConfig
from quadsim.sim.kernels import batch_kernel, kernel_constants
from quadsim.sim.loop import Simulator, flight_log
from quadsim.sim.termination import Contacts, outcome
from quadsim.trajectory import Trajectory
from quadsim.world import World

CHUNK = 256  # control steps of reference rows gathered, and of log rows buffered, at once
CONTACT_SENSOR = "quadsim_batch_contacts"
_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS.value


class BatchInterrupted(KeyboardInterrupt):
    """Ctrl-C during `fly_batch`; `flights` holds every flight up to that moment, in order
    (the ones still flying end with status INTERRUPTED)."""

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
    contacts: Contacts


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
    return _Scene(simulator, model, int(model.sensor(CONTACT_SENSOR).adr[0]), mujoco.MjData(model),
                  Contacts(model, simulator.vehicle.body_id))


@dataclass
class _Flight:
    """One flight's fixed inputs and its growing log."""

    scene: _Scene
    times: np.ndarray
    table: np.ndarray
    stop_at_goal: bool
    consts: np.ndarray
    state0: np.ndarray
    contacts0: float
    log: np.ndarray  # (N, log columns)


def _prepare(scene: _Scene, trajectory: Trajectory, stop_at_goal: bool) -> _Flight:
    sim, model = scene.simulator, scene.model
    times, table = sim.reference_table(trajectory)
    d = scene.scratch
    sim.start_hovering(model, d, table)
    state0 = np.empty(mujoco.mj_stateSize(model, _FULL))
    mujoco.mj_getState(model, d, state0, _FULL)
    consts = kernel_constants(controller_constants(sim.vehicle, sim.config.gains, sim.config.control_dt),
                              sim.mixer.constants, sim.limits(table, trajectory, stop_at_goal))
    return _Flight(scene, times, table, stop_at_goal, consts, state0, float(d.sensordata[scene.contact_adr]),
                   np.empty((len(table), sim.row.columns)))


def fly_batch(flights: Sequence[Simulator | World], trajectories: Sequence[Trajectory],
              config: SimConfig | None = None, stop_at_goal: bool | Sequence[bool] = True,
              threads: int = 0, engine: str | None = None) -> list[Flight]:
    """Fly `trajectories[i]` with `flights[i]` for every i; return the Flights in order, each
    equal to `Simulator(...).run(trajectories[i], stop_at_goal)`.

    flights: Simulators (each with its own world, config and controller) or Worlds (flown
        with `config`, default SimConfig()); flights may differ in world, gains, rates and
        length. The same Simulator or World object may appear many times: its scene is
        compiled once.
    stop_at_goal: one bool for all flights or one per flight (see Simulator.run).
    threads: 0 steps every flight on the calling thread (one core); n > 1 lets MuJoCo's
        rollout spread each step's physics over n threads (the kernel stays on one).
    engine: one of quadsim.jit.ENGINES, resolved by resolve_engine; None: each flight's
        config.engine. Flights whose engine resolves to "numba" and that fly the built-in
        se3 with no profile are stepped together; the others fly one by one.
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
    if engine is not None:
        resolve_engine(engine)  # a bad name fails before anything flies
    if config is not None and not isinstance(config, SimConfig):
        raise TypeError(f"config must be a SimConfig, got {type(config).__name__}")
    sims: dict[int, Simulator] = {}
    for item in flights:
        if id(item) not in sims:
            if isinstance(item, Simulator):
                sims[id(item)] = item
            elif isinstance(item, World):
                sims[id(item)] = Simulator(item, config if config is not None else SimConfig())
            else:
                raise TypeError(f"fly_batch flies Simulators or Worlds, got {type(item).__name__}")
    results: list[Flight | None] = [None] * len(flights)
    scenes: dict[int, _Scene] = {}
    together, indices = [], []
    # numba's load is paid once for the whole batch, so "auto" weighs it against every flight's steps.
    steps = sum(sims[id(item)].config.flight_steps(t.duration) for item, t in zip(flights, trajectories))
    try:
        for i, (item, trajectory, stop) in enumerate(zip(flights, trajectories, stops)):
            sim = sims[id(item)]
            if (sim.controller is None and sim.profile is None
                    and resolve_engine(engine or sim.config.engine, steps=steps) == "numba"):
                if id(sim) not in scenes:
                    scenes[id(sim)] = _scene(sim)
                together.append(_prepare(scenes[id(sim)], trajectory, stop))
                indices.append(i)
            else:
                results[i] = sim.run(trajectory, stop)
        if together:
            for i, flight in zip(indices, _Batch(together, threads).run()):
                results[i] = flight
    except BatchInterrupted as e:
        for i, flight in zip(indices, e.flights):
            results[i] = flight
        raise BatchInterrupted(_interrupted(results, flights, trajectories, sims)) from e
    except KeyboardInterrupt as e:
        raise BatchInterrupted(_interrupted(results, flights, trajectories, sims)) from e
    return results


def _interrupted(results, flights, trajectories, sims) -> list[Flight]:
    """results with the flights not flown yet as empty INTERRUPTED flights."""
    out = []
    for r, item, trajectory in zip(results, flights, trajectories):
        if r is None:
            sim = sims[id(item)]
            times, table = sim.reference_table(trajectory)
            empty = np.empty((0, sim.row.columns))
            r = Flight(Status.INTERRUPTED, "interrupted by the user at t=0.000 s", 0.0, table[0, 0:3].copy(), None,
                       flight_log(times, table, empty, sim.row, sim.vehicle, sim.actuation))
        out.append(r)
    return out


class _Batch:
    """The lock-step loop over the flights still in the air (the "active" set).

    Arrays with a flight axis hold only the active flights, in the order of `self.ids`
    (sorted by scene, so that each scene's flights are one contiguous slice, stepped by one
    rollout call in place); they are cut down, never reordered, when flights end. State is
    `self.state` (active, nstate), MuJoCo's mjSTATE_FULLPHYSICS [time, qpos, qvel, act]."""

    def __init__(self, flights: list[_Flight], threads: int):
        self.flights = flights
        self.results: list[Flight | None] = [None] * len(flights)
        self.scenes = list({id(f.scene): f.scene for f in flights}.values())
        scene_index = np.array([self.scenes.index(f.scene) for f in flights])
        self.ids = np.argsort(scene_index, kind="stable")
        self.scene_of = scene_index[self.ids]
        order = self.ids.tolist()
        self.consts = np.stack([flights[i].consts for i in order])
        self.state = np.stack([flights[i].state0 for i in order])
        self.contacts = np.array([flights[i].contacts0 for i in order])
        self.pre_state = self.state  # the state each flight's last physics substep started from
        # One pool for the batch; with threads=0 the rollout runs on this thread.
        self.rollout = mujoco.rollout.Rollout(nthread=threads if threads > 1 else 0)
        self.datas = {id(s): [mujoco.MjData(s.model) for _ in range(max(threads, 1))] for s in self.scenes}
        self.kernel = batch_kernel()
        self.k0 = 0
        self._buffers()
        self._regroup()
        self._gather(0)

    def run(self) -> list[Flight]:
        k = 0
        try:
            while len(self.ids):
                if k - self.k0 == CHUNK:
                    self._flush(k)
                    self._gather(k)
                ctrl, codes = np.empty((len(self.ids), 4)), np.zeros(len(self.ids), dtype=np.int64)
                self.kernel(self.consts, k, self.contacts, self.state, self.ref, k - self.k0, ctrl, self.buf, codes)
                if np.count_nonzero(codes):
                    ended = np.flatnonzero(codes)
                    self._end(k, ended, codes[ended])
                    flying = codes == 0
                    ctrl = ctrl[flying]
                    self._keep(k, np.flatnonzero(flying))
                    if not len(self.ids):
                        break
                self._step(ctrl)
                k += 1
        except KeyboardInterrupt:
            self._interrupt(k)
        return self.results

    # -- reference rows and log rows, CHUNK steps at a time -----------------------------
    def _buffers(self) -> None:
        n, sim = len(self.ids), self.flights[0].scene.simulator
        self.ref = np.zeros((n, CHUNK, REF_COLUMNS))
        self.buf = np.empty((n, CHUNK, sim.row.columns))  # log rows, flushed to the flights' logs

    def _gather(self, k0: int) -> None:
        """ref: (active, CHUNK, reference columns), the reference rows k0.. of each flight."""
        for col, i in enumerate(self.ids.tolist()):
            rows = self.flights[i].table[k0:k0 + CHUNK]
            self.ref[col, :len(rows)] = rows
        self.k0 = k0

    def _flush(self, k: int) -> None:
        """Copy the buffered log rows k0..k-1 of the active flights to their logs (of those
        still flying: a Ctrl-C inside _end finds some ended)."""
        n = k - self.k0
        if n <= 0:  # nothing buffered (a Ctrl-C in _keep finds k0 past k)
            return
        for col, i in enumerate(self.ids.tolist()):
            if self.results[i] is None:
                self.flights[i].log[self.k0:k] = self.buf[col, :n]

    def _end(self, k: int, cols: np.ndarray, codes: np.ndarray) -> None:
        self._flush(k)
        for col, code in zip(cols.tolist(), codes.tolist()):
            f = self.flights[self.ids[col]]
            sim = f.scene.simulator
            qpos, qvel = self.state[col, 1:8], self.state[col, 8:14]
            collided = self._collided_with(f, col) if self.contacts[col] > 0 else None
            status, message = outcome(code, k, sim.config, qpos.tolist(), qvel.tolist(), collided, f.stop_at_goal)
            self.results[self.ids[col]] = _flight(f, k, status, message, collided, qpos[0:3].copy())
            f.log = None  # its rows are the Flight's now; the buffer can go

    def _collided_with(self, f: _Flight, col: int) -> str:
        """The geom the flight's last physics substep touched, recomputed from the state that
        substep started from (collisions depend on it alone)."""
        scene = f.scene
        mujoco.mj_setState(scene.model, scene.scratch, self.pre_state[col], _FULL)
        mujoco.mj_forward(scene.model, scene.scratch)
        return scene.contacts.collided_with(scene.scratch)

    def _interrupt(self, k: int) -> None:
        self._flush(k)
        for i in self.ids.tolist():
            if self.results[i] is not None:  # ended in this step, before the Ctrl-C
                continue
            f = self.flights[i]
            dt = f.scene.simulator.config.control_dt
            self.results[i] = _flight(f, k, Status.INTERRUPTED, f"interrupted by the user at t={k * dt:.3f} s",
                                      None, None)
        raise BatchInterrupted(self.results)

    def _keep(self, k: int, cols: np.ndarray) -> None:
        """Cut every array with a flight axis down to the active flights `cols`, whose step k
        the kernel has computed, their log rows through k flushed: the buffers start again at
        k + 1 (cheaper than cutting them)."""
        self._flush(k + 1)
        self.k0 = k + 1  # from here on, a Ctrl-C flushes nothing from the buffers being replaced
        self.ids, self.scene_of = self.ids[cols], self.scene_of[cols]
        self.consts = np.ascontiguousarray(self.consts[cols])
        self.state = np.ascontiguousarray(self.state[cols])
        self.pre_state = np.ascontiguousarray(self.pre_state[cols])
        self.contacts = self.contacts[cols]
        if len(cols):
            self._buffers()
        self._regroup()
        self._gather(k + 1)

    # -- physics: one rollout call per scene, in place on its slice ---------------------
    def _regroup(self) -> None:
        """Per scene: its slice of the active flights, substeps and buffers."""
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

    def _step(self, ctrl: np.ndarray) -> None:
        """Step every flight with its rotor commands (active, 4); without substeps the rollout
        writes the new states straight into the rows of the new state array."""
        state0, state, pre = self.state, np.empty_like(self.state), None
        for a, b, models, datas, nstep, adr, out, sens in self.groups:
            if nstep == 1:
                self.rollout.rollout(models, datas, state0[a:b], ctrl[a:b, None], skip_checks=True, nstep=1,
                                     state=state[a:b, None], sensordata=sens)
            else:
                control = np.ascontiguousarray(np.broadcast_to(ctrl[a:b, None, :], (b - a, nstep, 4)))
                if pre is None:
                    pre = state0.copy()
                self.rollout.rollout(models, datas, state0[a:b], control, skip_checks=True, nstep=nstep,
                                     state=out, sensordata=sens)
                state[a:b] = out[:, -1]
                pre[a:b] = out[:, -2]
            self.contacts[a:b] = sens[:, -1, adr]
        self.pre_state = state0 if pre is None else pre
        self.state = state


def _flight(f: _Flight, n: int, status: Status, message: str, collided: str | None,
            end_position: np.ndarray | None) -> Flight:
    """The Flight of `f` after `n` logged control steps, built as Simulator.run builds it;
    end_position: (3,) m, the state that ended it (None: the last logged one)."""
    # A copy of the flown rows: the buffer is sized for the timeout, and a flight kept by the
    # caller should not hold the rows it never flew.
    sim, table = f.scene.simulator, f.table
    log = flight_log(f.times, table, f.log[:n].copy(), sim.row, sim.vehicle, sim.actuation)
    if end_position is None:
        end_position = log.position[-1] if n else np.asarray(table[0, 0:3])
    return Flight(status, message, n * sim.config.control_dt, end_position, collided, log)
