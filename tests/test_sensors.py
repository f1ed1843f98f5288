"""Motion capture, IMU and the Kalman filters, on synthetic trajectories."""

import math

import numpy as np
import pytest

from quadsim.profiles.schema import Estimator
from quadsim.profiles.schema import Imu as ImuProfile
from quadsim.profiles.schema import Mocap as MocapProfile
from quadsim.sim.sensors import Imu, KalmanFilter, Mocap, frame_steps, perturb_quaternion

RATE = 500.0


def test_frames_at_the_mocap_rate_reach_the_controller_after_the_latency():
    assert frame_steps(100.0, RATE, 21) == [0, 5, 10, 15, 20]
    assert frame_steps(None, RATE, 3) == [0, 1, 2]
    mocap = Mocap(MocapProfile(rate=100.0, latency=0.004), RATE, 50, np.random.default_rng(0))
    got = {}
    for k in range(50):
        frame = mocap.update(k, (k * 1.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0))
        if frame is not None:
            got[k] = frame
    assert sorted(got) == [k + 2 for k in range(0, 50, 5) if k + 2 < 50]
    pos, quat, taken = got[7]
    assert taken == 5 and pos == (5.0, 0.0, 1.0) and quat == (1.0, 0.0, 0.0, 0.0)


def test_mocap_noise_and_dropout_have_their_statistics():
    n = 20_000
    mocap = Mocap(MocapProfile(position_noise=0.001, attitude_noise=0.01, dropout=0.2), RATE, n, np.random.default_rng(1))
    frames = [mocap.update(k, (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)) for k in range(n)]
    kept = [f for f in frames if f is not None]
    assert len(kept) / n == pytest.approx(0.8, abs=0.02)
    pos = np.array([f[0] for f in kept])
    np.testing.assert_allclose(pos.std(axis=0), 0.001, rtol=0.05)
    angles = np.array([2 * math.acos(min(1.0, abs(f[1][0]))) for f in kept])
    # |r| of a 3-D Gaussian rotation vector: its RMS is sqrt(3) sigma.
    assert math.sqrt((angles**2).mean()) == pytest.approx(math.sqrt(3) * 0.01, rel=0.05)


def test_perturb_quaternion_rotates_by_the_vector():
    q = (math.cos(0.3), 0.0, 0.0, math.sin(0.3))  # yaw 0.6
    p = perturb_quaternion(q, 0.0, 0.0, 0.1)
    assert np.linalg.norm(p) == pytest.approx(1.0)
    assert 2 * math.atan2(p[3], p[0]) == pytest.approx(0.7)


def test_imu_adds_bias_and_noise():
    imu = Imu(ImuProfile(gyro_noise=0.01, gyro_bias=(0.1, 0, 0), accel_noise=0.05), 1 / RATE, 10_000, np.random.default_rng(2))
    samples = np.array([imu.gyro(k, 0.0, 0.0, 0.0) + imu.accel(k, 0.0, 0.0, 9.81) for k in range(10_000)])
    np.testing.assert_allclose(samples.mean(axis=0), [0.1, 0, 0, 0, 0, 9.81], atol=3e-3)
    np.testing.assert_allclose(samples.std(axis=0), [0.01] * 3 + [0.05] * 3, rtol=0.05)


def _fly_filter(kind: str, noise: float, seed: int = 3):
    """A 0.5 Hz, 0.5 m circle (1.6 m/s, 4.9 m/s^2) seen by a 100 Hz mocap: (true v, estimated v,
    finite differences of the frames)."""
    dt, n = 1 / RATE, 5000
    t = np.arange(n) * dt
    w = math.pi
    p = np.column_stack([0.5 * np.cos(w * t), 0.5 * np.sin(w * t), 1 + 0 * t])
    v = np.column_stack([-0.5 * w * np.sin(w * t), 0.5 * w * np.cos(w * t), 0 * t])
    a = np.column_stack([-0.5 * w * w * np.cos(w * t), -0.5 * w * w * np.sin(w * t), 0 * t])
    mocap = Mocap(MocapProfile(rate=100.0, position_noise=noise), RATE, n, np.random.default_rng(seed))
    kf = KalmanFilter(Estimator(type=kind), noise, dt, p[0], v[0])
    est, fd, last = [], [], None
    for k in range(n):  # the estimate is of time k dt: fold in what arrived, read it, move it on
        frame = mocap.update(k, (*p[k], 1.0, 0.0, 0.0, 0.0))
        if frame is not None:
            kf.update(frame[0])
            if last is not None:
                fd.append((np.subtract(frame[0], last[0]) / ((frame[2] - last[2]) * dt), k))
            last = frame
        est.append(list(kf.v))
        kf.predict(a[k].tolist() if kind == "kalman_imu" else (0.0, 0.0, 0.0))
    return v, np.array(est), fd


@pytest.mark.parametrize("kind", ["kalman", "kalman_imu"])
def test_kalman_velocity_beats_differencing_the_mocap(kind):
    v, est, fd = _fly_filter(kind, noise=0.001)
    rms_kf = np.sqrt(((est[500:] - v[500:]) ** 2).sum(axis=1).mean())
    rms_fd = np.sqrt(np.mean([((d - v[k]) ** 2).sum() for d, k in fd[50:]]))
    assert rms_kf < rms_fd
    assert rms_kf < (0.2 if kind == "kalman" else 0.05)


def test_kalman_with_the_accelerometer_tracks_exactly_without_noise():
    v, est, _ = _fly_filter("kalman_imu", noise=0.0)
    assert np.abs(est - v).max() < 1e-2


def test_latencies_round_to_the_nearest_control_step_halves_up():
    from quadsim.sim.sensors import steps_of

    dt = 1.0 / 500.0  # the lab's 5 ms radio is 2.5 steps: 3, not round()'s 2
    assert [steps_of(s, dt) for s in (0.0, 0.001, 0.003, 0.004, 0.005, 0.0061)] == [0, 1, 2, 2, 3, 3]


def test_imu_latency_delays_both_samples_by_whole_control_steps():
    imu = Imu(ImuProfile(latency=0.004), 1 / RATE, 10, np.random.default_rng(0))
    got = [(imu.gyro(k, k, 0.0, 0.0)[0], imu.accel(k, 0.0, 0.0, 10.0 + k)[2]) for k in range(6)]
    assert got == [(0, 10), (0, 10), (0, 10), (1, 11), (2, 12), (3, 13)]  # two steps late, the first held before


def test_the_loops_gyro_is_mujocos_gyro_of_the_current_state():
    """The profiled loop reads the gyro as qvel[3:6] (the imu site has the body's axes): the
    value MuJoCo's gyro sensor gives once its sensors are computed for that state."""
    import mujoco

    from quadsim.sim import Simulator, open_world

    model = Simulator(open_world()).model
    model.opt.disableflags &= ~mujoco.mjtDisableBit.mjDSBL_SENSOR.value  # the Simulator skips them (its flights read none): on, to read the gyro
    data = mujoco.MjData(model)
    rng = np.random.default_rng(4)
    adr = model.sensor("gyro").adr[0]
    for _ in range(5):
        q = rng.normal(size=4)
        data.qpos[3:7] = q / np.linalg.norm(q)
        data.qvel[:] = rng.normal(0, 3, 6)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(data.sensordata[adr:adr + 3], data.qvel[3:6], rtol=1e-12, atol=1e-12)
