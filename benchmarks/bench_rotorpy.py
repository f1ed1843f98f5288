"""quadsim side by side with RotorPy on the same trajectory (issue target 2).

    pip install -e ".[bench]"                     # rotorpy, only for this benchmark
    python benchmarks/bench_rotorpy.py            # map1 at 1.5 m/s, 3 repeats
    python benchmarks/bench_rotorpy.py --map switchback --repeats 5

One run flies one trajectory in both simulators:
- quadsim plans the map and exports the plan as a Crazyflie polynomial CSV
  (quadsim.planning.export); both simulators fly that file: quadsim reads it back with
  load_crazyflie_csv, RotorPy through CSVTrajectory below, a separate evaluation of the
  same polynomials (its update(t) returns RotorPy's flat-output dict).
- Same rate (500 Hz control and physics steps; RotorPy's Environment steps its vehicle at
  sim_rate with solve_ivp), same duration (the trajectory plus --settle seconds), both run
  to the end (quadsim stop_at_goal=False, RotorPy terminate=False), recording off.
- Each its own Crazyflie and SE(3) controller: quadsim's MuJoCo model with the report's
  gains; RotorPy's `crazyflie_params`, `Multirotor` (its defaults: aerodynamic drag on,
  solve_ivp RK45) and `SE3Control`, in its default Environment (empty world, default IMU and
  mocap models sampled every step, controller fed the true state).
Printed: wall time per simulated second (median over repeats, the two interleaved), the
speed-up, and position tracking error (RMS and max of |p - p_ref| while the reference moves,
and over the whole run).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np
from bench_loop import machine, median, timed
from results import figure, save

from quadsim.planning.export import crazyflie_csv, load_crazyflie_csv
from quadsim.planning.pipeline import plan
from quadsim.sim import SimConfig, Simulator
from quadsim.world import load_world, resolve_map_path

SPEEDUP_TARGET = 50.0
RATE = 500.0  # Hz


class CSVTrajectory:
    """A Crazyflie polynomial CSV (`Duration,x^0..x^7,y^0..,z^0..,yaw^0..`) as a RotorPy
    trajectory: update(t) -> {x, x_dot, x_ddot, x_dddot, x_ddddot (3,) m.., yaw, yaw_dot,
    yaw_ddot}. Time is clamped to [0, duration]: before, the start; after, the end point."""

    def __init__(self, path: str | Path):
        rows = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        self.durations = rows[:, 0]
        self.breaks = np.concatenate([[0.0], np.cumsum(self.durations)])
        coeffs = rows[:, 1:].reshape(len(rows), 4, 8)  # piece, axis (x, y, z, yaw), power ascending
        # derivatives[d][piece, axis, power]: coefficients of the d-th derivative.
        self.derivatives = [coeffs]
        for _ in range(4):
            c = self.derivatives[-1]
            self.derivatives.append(c[:, :, 1:] * np.arange(1, c.shape[2]))
        self.duration = float(self.breaks[-1])

    def update(self, t: float) -> dict:
        t = min(max(float(t), 0.0), self.duration)
        i = min(max(int(np.searchsorted(self.breaks, t, side="right")) - 1, 0), len(self.durations) - 1)
        tau = t - self.breaks[i]
        values = [np.polynomial.polynomial.polyval(tau, d[i].T) for d in self.derivatives]  # each (4,)
        return {"x": values[0][:3], "x_dot": values[1][:3], "x_ddot": values[2][:3],
                "x_dddot": values[3][:3], "x_ddddot": values[4][:3],
                "yaw": float(values[0][3]), "yaw_dot": float(values[1][3]), "yaw_ddot": float(values[2][3])}


def rotorpy_flight(csv_path: Path, t_final: float, seed: int = 0):
    """RotorPy's Crazyflie flying the CSV for t_final seconds: (times, positions, references)."""
    from rotorpy.controllers.quadrotor_control import SE3Control
    from rotorpy.environments import Environment
    from rotorpy.vehicles.crazyflie_params import quad_params
    from rotorpy.vehicles.multirotor import Multirotor

    trajectory = CSVTrajectory(csv_path)
    start = trajectory.update(0.0)["x"]
    hover_speed = np.sqrt(quad_params["mass"] * 9.81 / (4 * quad_params["k_eta"]))
    initial = {"x": start, "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3),
               "wind": np.zeros(3), "rotor_speeds": np.full(4, hover_speed)}
    np.random.seed(seed)  # RotorPy's IMU and mocap noise draw from the global generator
    env = Environment(vehicle=Multirotor(quad_params, initial_state=initial), controller=SE3Control(quad_params),
                      trajectory=trajectory, sim_rate=RATE)
    result = env.run(t_final=t_final, terminate=False)
    return result["time"], result["state"]["x"], result["flat"]["x"], str(result["exit"].value)


def errors(t, p, p_ref, moving_until: float) -> tuple[float, float, float, float]:
    """RMS and max |p - p_ref| (m) while t <= moving_until, then over the whole run."""
    e = np.linalg.norm(p - p_ref, axis=1)
    m = t <= moving_until
    return (float(np.sqrt(np.mean(e[m] ** 2))), float(e[m].max()),
            float(np.sqrt(np.mean(e ** 2))), float(e.max()))


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", default="map1")
    ap.add_argument("--speed", type=float, default=1.5, help="planned mean speed, m/s")
    ap.add_argument("--settle", type=float, default=1.0, help="s flown after the trajectory ends")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    try:
        import rotorpy
    except ImportError:
        raise SystemExit("bench_rotorpy needs RotorPy: pip install -e '.[bench]'") from None

    print(f"machine: {machine()}; rotorpy {getattr(rotorpy, '__version__', '3.x')}")
    world = load_world(resolve_map_path(args.map))
    planned = plan(world, speed=args.speed).trajectory
    with tempfile.TemporaryDirectory() as tmp:
        csv = Path(tmp) / f"{args.map}.csv"
        csv.write_text(crazyflie_csv(planned))
        trajectory = load_crazyflie_csv(csv)
        sim = Simulator(world, SimConfig(control_rate=RATE, settle_time=args.settle))
        flight = sim.run(trajectory, stop_at_goal=False)
        t_final = len(flight.log) * sim.config.control_dt
        print(f"trajectory: {args.map} at {args.speed} m/s, {trajectory.pieces} pieces, "
              f"{trajectory.duration:.2f} s + {args.settle:g} s settle = {t_final:.3f} s at {RATE:g} Hz "
              f"({len(flight.log)} control steps), via {csv.name}\n")

        q_wall, r_wall = [], []
        for r in range(args.repeats):
            w, _, flight = timed(sim.run, trajectory, False)
            q_wall.append(w / t_final)
            w, _, rp = timed(rotorpy_flight, csv, t_final)
            r_wall.append(w / (rp[0][-1]))
        rp_t, rp_p, rp_ref, rp_exit = rp

    log = flight.log
    q_err = errors(log.time, log.position, log.desired_position, trajectory.duration)
    r_err = errors(rp_t, rp_p, rp_ref, trajectory.duration)
    speedup = median(r_wall) / median(q_wall)
    print(f"{'':10s} {'wall s per sim s':>17s} {'x real time':>12s} {'steps':>7s} "
          f"{'RMS err moving':>15s} {'max err moving':>15s} {'RMS err all':>12s} {'max err all':>12s}  end")
    for name, wall, n, e, end in (("quadsim", q_wall, len(log), q_err, str(flight.status)),
                                  ("RotorPy", r_wall, len(rp_t), r_err, rp_exit)):
        print(f"{name:10s} {median(wall):17.5f} {1 / median(wall):12.1f} {n:7d} "
              f"{e[0] * 100:13.2f}cm {e[1] * 100:13.2f}cm {e[2] * 100:10.2f}cm {e[3] * 100:10.2f}cm  {end}")
    no_worse = q_err[0] <= r_err[0] and q_err[1] <= r_err[1]
    print(f"\nquadsim is {speedup:.0f}x faster per simulated second (target >= {SPEEDUP_TARGET:g}x: "
          f"{'MET' if speedup >= SPEEDUP_TARGET else 'MISSED'}); tracking error no worse (RMS and max while "
          f"moving): {'MET' if no_worse else 'MISSED'}")
    save("bench_rotorpy", [
        figure(f"against RotorPy on the same trajectory ({args.map}), per simulated second", speedup, "x faster",
               target=f">= {SPEEDUP_TARGET:g}", met=speedup >= SPEEDUP_TARGET),
        figure("tracking error while moving, RMS: quadsim", q_err[0] * 100, "cm", target="<= RotorPy's", met=no_worse),
        figure("tracking error while moving, RMS: RotorPy", r_err[0] * 100, "cm")])


if __name__ == "__main__":
    main()
