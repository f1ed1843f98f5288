"""A flip: the Crazyflie rolls through 360 degrees on a schedule of body rates and recovers
to hover, the report's wish. A controller plug-in that switches from position hold (the
firmware's Mellinger, built in) to collective thrust + body rates (CTBR) and back.

    python examples/flip.py --record flip.rrd        # hover at 1.5 m, flip at t = 1 s, hover again
    quadsim fly maps/map1.json --controller examples/flip.py:Flip

The schedule, as Crazyflie flips are flown: boost (thrust up, no rotation) to gain height;
roll at a fixed rate on little thrust until the measured roll (the integral of the body roll
rate) is stop_angle short of a turn; let the attitude loop finish the turn and brake (thrust +
attitude: hover thrust, level at the current heading) until the vehicle is level and still;
then hand back to the position controller, which returns it to the reference. Three command
levels in one plug-in: CTBR, thrust + attitude, and the Mellinger's thrust + moments.
"""

from __future__ import annotations

import argparse
import math

from quadsim.control import CTBR, ThrustAttitude
from quadsim.control.mellinger import Mellinger


class Flip:
    """flip_time s into the flight; boost_time s at boost x weight; then roll_rate rad/s about
    body x at roll_thrust x weight until the roll rate integrates to 2 pi - stop_angle rad;
    then level at hover thrust until within level_tilt rad of level, turning under
    settled_rate rad/s."""

    flip_time = 1.0
    boost, boost_time = 1.7, 0.18
    roll_rate, roll_thrust = 25.0, 0.35
    stop_angle = 0.9  # rad short of a turn where the attitude loop takes over and completes it
    settled_rate = 0.5
    level_tilt = 0.05

    def __init__(self, vehicle):
        self.hold = Mellinger(vehicle)
        self.weight = vehicle.mass * vehicle.gravity
        self.reset()

    def reset(self):
        self.hold.reset()
        self.phase = "hold"
        self.rolled = 0.0  # rad, integral of the body roll rate since the roll began
        self.last_t = None

    def update(self, t, state, reference):
        dt = 0.0 if self.last_t is None else t - self.last_t
        self.last_t = t
        if self.phase == "hold" and t >= self.flip_time:
            self.phase = "boost"
        if self.phase == "boost" and t >= self.flip_time + self.boost_time:
            self.phase = "roll"
        if self.phase == "roll":
            self.rolled += float(state.angular_velocity[0]) * dt
            if self.rolled >= 2.0 * math.pi - self.stop_angle:
                self.phase = "level"
        elif self.phase == "level":
            self.rolled += float(state.angular_velocity[0]) * dt
            w, x, y, z = state.quaternion
            tilt = math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y)))  # body z from world z
            if tilt < self.level_tilt and math.hypot(*state.angular_velocity) < self.settled_rate:
                self.phase = "recover"
                self.hold.reset()  # forget the integrals wound up before the flip
        if self.phase == "boost":
            return CTBR(self.boost * self.weight, (0.0, 0.0, 0.0))
        if self.phase == "roll":
            return CTBR(self.roll_thrust * self.weight, (self.roll_rate, 0.0, 0.0))
        if self.phase == "level":
            w, x, y, z = state.quaternion
            heading = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
            return ThrustAttitude(self.weight, (math.cos(heading / 2), 0.0, 0.0, math.sin(heading / 2)))
        return self.hold.update(t, state, reference)


def main(argv=None):
    import quadsim
    from quadsim.planning.trajectory import Hover
    from quadsim.sim import SimConfig, Simulator, open_world

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--record", metavar="FILE.rrd", help="write the flight to a rerun recording")
    parser.add_argument("--height", type=float, default=1.5, help="hover height, m (default 1.5)")
    args = parser.parse_args(argv)
    point = (0.0, 0.0, args.height)
    world = open_world(center=point)
    flight = Simulator(world, SimConfig(), controller=Flip).run(Hover(point, duration=4.0))
    log = flight.log
    rolled = math.degrees(sum(log.body_rates[:, 0]) * (log.time[1] - log.time[0]))
    offset = math.dist(log.position[-1], point)
    print(f"{flight.status.value}: rolled {rolled:.0f} deg, {100 * offset:.1f} cm from the hover point "
          f"at t = {log.time[-1]:.2f} s")
    if args.record:
        quadsim.record_flight(args.record, world, flight)
        print(f"recorded {args.record}")
    return 0 if flight.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
