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

from quadsim.profiles.schema import Estimator, Imu as ImuProfile, Mocap as MocapProfile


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
    a = math.sqrt(rx * rx + ry * ry + rz * rz)
    if a < 1e-15:
        return tuple(q)
    s = math.sin(0.5 * a) / a
    bw, bx, by, bz = math.cos(0.5 * a), rx * s, ry * s, rz * s
    w, x, y, z = q
    return (w * bw - x * bx - y * by - z * bz,
            w * bx + x * bw + y * bz - z * by,
            w * by - x * bz + y * bw + z * bx,
            w * bz + x * by - y * bx + z * bw)


class Mocap:
    """update(k, qpos) once a control step with the true [x, y, z, qw, qx, qy, qz]; returns the
    frame (position (3,), quaternion (4,), capture step) that reaches the controller at step k,
    or None when none does."""

    def __init__(self, mocap: MocapProfile, control_rate: float, n_steps: int, rng: np.random.Generator):
        steps = frame_steps(mocap.rate, control_rate, n_steps)
        self.latency = steps_of(mocap.latency, 1.0 / control_rate)
        noise = np.hstack([rng.standard_normal((len(steps), 3)) * mocap.position_noise,
                           rng.standard_normal((len(steps), 3)) * mocap.attitude_noise])
        kept = rng.random(len(steps)) >= mocap.dropout
        self.frames = {k: noise[j].tolist() for j, k in enumerate(steps) if kept[j]}
        self.pending: list = []

    def update(self, k: int, qpos):
        n = self.frames.get(k)
        if n is not None:
            pos = (qpos[0] + n[0], qpos[1] + n[1], qpos[2] + n[2])
            quat = perturb_quaternion(qpos[3:7], n[3], n[4], n[5])
            self.pending.append((k + self.latency, pos, quat, k))
        if self.pending and self.pending[0][0] <= k:
            _, pos, quat, taken = self.pending.pop(0)
            return pos, quat, taken
        return None


class Imu:
    """read(k, gyro, accel) -> (gyro (3,), accel (3,)) body frame, noisy and biased."""

    def __init__(self, imu: ImuProfile, n_steps: int, rng: np.random.Generator):
        self.gyro_bias, self.accel_bias = tuple(imu.gyro_bias), tuple(imu.accel_bias)
        self.noise = np.hstack([rng.standard_normal((n_steps, 3)) * imu.gyro_noise,
                                rng.standard_normal((n_steps, 3)) * imu.accel_noise]).tolist()

    def read(self, k: int, gyro, accel):
        n, bg, ba = self.noise[k], self.gyro_bias, self.accel_bias
        return ((gyro[0] + bg[0] + n[0], gyro[1] + bg[1] + n[1], gyro[2] + bg[2] + n[2]),
                (accel[0] + ba[0] + n[3], accel[1] + ba[1] + n[4], accel[2] + ba[2] + n[5]))


class KalmanFilter:
    """Position and velocity (world frame) from mocap positions, three independent axes.

    predict(dt, accel) moves the estimate on by dt seconds, with `accel` (world m/s^2, gravity
    removed) as a known input (zero: constant velocity); white acceleration of standard
    deviation `acceleration_std` is the process noise. update(position) folds in a measurement
    of standard deviation `position_std` (m). A control step folds in the frame that arrived,
    reads the estimate, then predicts to the next step."""

    def __init__(self, estimator: Estimator, position_std: float, position, velocity=(0.0, 0.0, 0.0)):
        self.q = estimator.acceleration_std ** 2
        self.r = max(position_std, 1e-6) ** 2
        self.p, self.v = list(position), list(velocity)
        self.cov = [[self.r, 0.0, self.r] for _ in range(3)]  # per axis [P_pp, P_pv, P_vv]

    def predict(self, dt: float, accel=(0.0, 0.0, 0.0)) -> None:
        q, p, v, cov = self.q, self.p, self.v, self.cov
        q11, q12, q22 = 0.25 * q * dt ** 4, 0.5 * q * dt ** 3, q * dt * dt
        h = 0.5 * dt * dt
        for i in range(3):
            a, vi = accel[i], v[i]
            p[i] += vi * dt + h * a
            v[i] = vi + a * dt
            c = cov[i]
            pv, vv = c[1], c[2]
            c[0] += 2 * dt * pv + dt * dt * vv + q11
            c[1] = pv + dt * vv + q12
            c[2] = vv + q22

    def update(self, position) -> None:
        p, v = self.p, self.v
        for i in range(3):
            pp, pv, vv = self.cov[i]
            s = pp + self.r
            k0, k1 = pp / s, pv / s
            y = position[i] - p[i]
            p[i] += k0 * y
            v[i] += k1 * y
            self.cov[i] = [(1 - k0) * pp, (1 - k0) * pv, vv - k1 * pv]
