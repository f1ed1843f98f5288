"""Sensors and estimators between the physics and the controller: motion capture, IMU, Kalman filters.

All plain floats (they run every control step) and all randomness drawn up front from the
flight's generator, so that a seed gives the same flight bit for bit.

- Mocap (a Vicon): frames at `rate`, each the true pose plus Gaussian position noise and a small
  random rotation, lost with probability `dropout` (the last frame is held), reaching the
  controller `latency` seconds after it was taken (rounded to control steps).
- Imu: MuJoCo's gyro and accelerometer (body frame) plus white noise and a constant bias.
- KalmanFilter: per axis a constant-velocity (or, with the accelerometer, a constant-input)
  model of position and velocity, updated with each mocap position as it arrives.
"""

from __future__ import annotations

import math

import numpy as np

from quadsim.control.rotation import quaternion_from_rotation_vector, quaternion_product
from quadsim.profiles.schema import Estimator
from quadsim.profiles.schema import Imu as ImuProfile
from quadsim.profiles.schema import Mocap as MocapProfile


def steps_of(latency: float, dt: float) -> int:
    """A latency (s) in whole control steps of dt (s), halves rounded up (Python's round() takes
    2.5 to 2: a 5 ms latency at 500 Hz would fly as 4 ms)."""
    return int(math.floor(latency / dt + 0.5))


def frame_steps(rate: float | None, control_rate: float, n_steps: int) -> list[int]:
    """Control steps (< n_steps) at which frames are taken: every step when rate is None."""
    if rate is None or rate >= control_rate:
        return list(range(n_steps))
    ratio = control_rate / rate
    steps, j = [], 0
    while (k := int(round(j * ratio))) < n_steps:
        steps.append(k)
        j += 1
    return steps


def perturb_quaternion(q, rx: float, ry: float, rz: float):
    """q (w, x, y, z) times the rotation of the small rotation vector (rx, ry, rz), body side."""
    return quaternion_product(*q, *quaternion_from_rotation_vector(rx, ry, rz))


class Mocap:
    """update(k, qpos) with the true [x, y, z, qw, qx, qy, qz] at control step k, at least at every
    step in `events` (in increasing k); returns the frame (position (3,), quaternion (4,), capture
    step) that reaches the controller at step k, or None when none does (always None off `events`)."""

    def __init__(self, mocap: MocapProfile, control_rate: float, n_steps: int, rng: np.random.Generator):
        steps = frame_steps(mocap.rate, control_rate, n_steps)
        self.latency = steps_of(mocap.latency, 1.0 / control_rate)
        noise = np.hstack([rng.standard_normal((len(steps), 3)) * mocap.position_noise,
                           rng.standard_normal((len(steps), 3)) * mocap.attitude_noise])
        kept = (rng.random(len(steps)) >= mocap.dropout).tolist()
        self.frames = {k: n for k, n, keep in zip(steps, noise.tolist(), kept) if keep}
        self.pending: list = []
        # The steps at which update() does anything (a frame taken or arriving): the loop calls it only then.
        self.events = frozenset(self.frames) | {k + self.latency for k in self.frames}

    def update(self, k: int, qpos):
        n = self.frames.get(k)
        if n is not None:
            frame = ((qpos[0] + n[0], qpos[1] + n[1], qpos[2] + n[2]),
                     perturb_quaternion(qpos[3:7], n[3], n[4], n[5]), k)
            if not self.latency:
                return frame
            self.pending.append((k + self.latency, frame))
        if self.pending and self.pending[0][0] <= k:
            return self.pending.pop(0)[1]
        return None


class Imu:
    """gyro(k, wx, wy, wz) (rad/s) and accel(k, ax, ay, az) (m/s^2): the body-frame samples
    read at control step k, given the true ones of step k: those of `latency` earlier (the
    first one before the start), noisy and biased. Both noise series are drawn up front, so
    reading one and not the other leaves the flight's random stream as it is."""

    __slots__ = ("gyro_bias", "accel_bias", "gyro_noise", "accel_noise", "delay", "gyro_line", "accel_line")

    def __init__(self, imu: ImuProfile, control_dt: float, n_steps: int, rng: np.random.Generator):
        self.gyro_bias, self.accel_bias = tuple(imu.gyro_bias), tuple(imu.accel_bias)
        self.gyro_noise = (rng.standard_normal((n_steps, 3)) * imu.gyro_noise).tolist()
        self.accel_noise = (rng.standard_normal((n_steps, 3)) * imu.accel_noise).tolist()
        self.delay = steps_of(imu.latency, control_dt)
        self.gyro_line, self.accel_line = [], []  # the last `delay` true samples, oldest first

    def gyro(self, k: int, wx: float, wy: float, wz: float) -> tuple[float, float, float]:
        if self.delay:
            wx, wy, wz = _delayed(self.gyro_line, self.delay, (wx, wy, wz))
        n, b = self.gyro_noise[k], self.gyro_bias
        return wx + b[0] + n[0], wy + b[1] + n[1], wz + b[2] + n[2]

    def accel(self, k: int, ax: float, ay: float, az: float) -> tuple[float, float, float]:
        if self.delay:
            ax, ay, az = _delayed(self.accel_line, self.delay, (ax, ay, az))
        n, b = self.accel_noise[k], self.accel_bias
        return ax + b[0] + n[0], ay + b[1] + n[1], az + b[2] + n[2]


def _delayed(line: list, delay: int, sample):
    """The sample `delay` calls before this one (the first one, until there is one)."""
    if not line:
        line.extend([sample] * delay)
    line.append(sample)
    return line.pop(0)


class KalmanFilter:
    """Position and velocity (world frame) from mocap positions, three independent axes.

    predict(accel) moves the estimate on by one control step of dt seconds, with `accel` (world
    m/s^2, gravity removed) as a known input (zero: constant velocity); white acceleration of
    standard deviation `acceleration_std` is the process noise. update(position) folds in a
    measurement of standard deviation `position_std` (m). A control step folds in the frame that
    arrived, reads the estimate, then predicts to the next step. The three axes start with the
    same covariance and see the same noises at the same steps, so they share one covariance
    (and one gain): computed once, it is what each axis would compute alone."""

    __slots__ = ("r", "p", "v", "cov", "dt", "h", "dt2", "two_dt", "q11", "q12", "q22")

    def __init__(self, estimator: Estimator, position_std: float, dt: float, position, velocity=(0.0, 0.0, 0.0)):
        q = estimator.acceleration_std ** 2
        self.r = max(position_std, 1e-6) ** 2
        self.p, self.v = list(position), list(velocity)
        self.cov = (self.r, 0.0, self.r)  # [P_pp, P_pv, P_vv] of every axis
        self.dt, self.h, self.dt2, self.two_dt = dt, 0.5 * dt * dt, dt * dt, 2 * dt
        self.q11, self.q12, self.q22 = 0.25 * q * dt ** 4, 0.5 * q * dt ** 3, q * dt * dt

    def predict(self, accel=(0.0, 0.0, 0.0)) -> None:
        p, v, dt, h = self.p, self.v, self.dt, self.h
        ax, ay, az = accel
        vx, vy, vz = v
        p[0] += vx * dt + h * ax
        p[1] += vy * dt + h * ay
        p[2] += vz * dt + h * az
        v[0], v[1], v[2] = vx + ax * dt, vy + ay * dt, vz + az * dt
        pp, pv, vv = self.cov
        self.cov = (pp + (self.two_dt * pv + self.dt2 * vv + self.q11), pv + dt * vv + self.q12, vv + self.q22)

    def update(self, position) -> None:
        p, v = self.p, self.v
        pp, pv, vv = self.cov
        s = pp + self.r
        k0, k1 = pp / s, pv / s
        for i in range(3):
            y = position[i] - p[i]
            p[i] += k0 * y
            v[i] += k1 * y
        self.cov = ((1 - k0) * pp, (1 - k0) * pv, vv - k1 * pv)
