"""Identify a profile's parameters from flight logs: equation error on the vehicle's own equations
of motion, both sides of each filtered alike, solved with scipy's least_squares.

Each commanded rotor thrust u_i (N) reaches the rotor through the battery and the motor's
first-order lag: T_i = lag_tau((V / V_full)^n u_i), n = 2 for an uncompensated battery, 0 for a
compensated one (quadsim.physics.actuation). With Omega_i = sqrt(T_i / k_f), v_i the air velocity
at rotor i (body frame) and R the attitude:

    translational (world):  m (a + g e3) = s R [e3 sum T + d (sum T) + F_drag]
                            F_drag = -sum_i Omega_i (k_d v_ix, k_d v_iy, k_z v_iz) - |v| C v
    rotational (roll, pitch, about the centre of mass c):
                            J w' + w x J w = s' sum_i (r_i - c) x T_i e3 + M_inflow(k_z)

Given tau and n the equations are linear in the rest (variable projection): least_squares moves
tau and n, a linear solve gives 1/m, k_d/m, k_z/m, C/m, the thrust axis' tilt d, the rotational
gain s' and the offset c. The accelerations come from the log: the simulator's own discrete steps
in a recording at the control rate (the equations then hold exactly: a_k is the second difference
of the positions, the lag acts on the held commands); otherwise centred differences (or the
accelerometer and gyro), with the model side given the same window. Both sides are low-passed by
the same zero-phase filter, so no filter lag biases tau.

Mass and thrust coefficient only appear as their ratio s / m: the fit takes the model's thrust
coefficient (s = 1) unless the take-off mass is given (weighed), and then finds s. The rotational
gain s' (the thrust over the model's inertia) is a check on s. A centre-of-mass offset and a
pattern of weak rotors make the same static moments; the fit finds the moment, as an offset.

The uncertainties are statistical: the covariance of the solution, scaled by the residuals and by
the samples the filter makes dependent; what the model leaves out is not in them.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, lfilter, sosfiltfilt
from scipy.spatial.transform import Rotation
from threadpoolctl import threadpool_limits

from quadsim.fit.data import FlightData, LogError, model_vehicle
from quadsim.fit.estimates import Estimate, FitResult
from quadsim.fit.latency import frames_against_accelerometer, frames_against_truth
from quadsim.physics.aero import ground_effect_gain
from quadsim.profiles import Profile, as_profile
from quadsim.world.vehicle import Vehicle

MIN_AIRBORNE = 2.0  # s of flight a log needs
EDGE = 0.3  # s dropped at each end of a stretch of flight: take-off, landing, the filter's ends
ROTATIONAL_MIN_RATE = 200.0  # Hz: slower logs alias the attitude loop's commands
MAX_CUTOFF = 40.0  # Hz, the low-pass both sides of the equations share
CUTOFF_FRACTION = 0.3  # of the sample rate, at most
TAU_RANGE = (0.002, 0.2)  # s, the motor time constants searched
EXPONENT_RANGE = (-1.0, 4.0)  # battery exponents searched
MIN_VOLTAGE_SPAN = 0.1  # V of sag before the battery's exponent can be told
MIN_HORIZONTAL_SPEED = 0.5  # m/s: rotor drag needs this much
MIN_VERTICAL_SPEED = 0.2  # m/s: induced inflow needs climbs and descents this fast
MIN_BODY_DRAG_SPEED = 2.0  # m/s: parasitic drag (v^2) parts from rotor drag (Omega v) only this fast
MAX_PAYLOAD_OFFSET = 0.1  # m: a payload's offset beyond this is rotor asymmetry, not a payload
MIN_STATIC_OFFSET = 0.0005  # m: a smaller centre-of-mass offset is not worth unequal rotors in a profile
# A parameter is identified when its standard error is below these (relative, or absolute, unit of the
# key) and, for the drags, the flight was as fast as MIN_*_SPEED (95th percentile): the standard error
# trusts the model, which a slow flight's tiny drag does not test.
RELATIVE_LIMIT = {"motors.time_constant": 0.2, "aero.k_d": 0.25, "aero.k_z": 0.5}
ABSOLUTE_LIMIT = {"payload.mass": 0.0005, "payload.offset": 0.002, "aero.body_drag": 0.002,
                  "mocap.latency": 0.003}

# What identifies each parameter, for the identifiability table and the messages.
MANOEUVRES = {
    "payload.mass": "any flight with 2 s in the air (hover is enough)",
    "payload.offset": "hover: the static roll and pitch moments the rotors hold",
    "motors.thrust_scale": "hover, with the weighed take-off mass (--mass)",
    "motors.time_constant": "steps or a fast circle, rotor commands and attitude logged at >= 200 Hz "
                            "(or the accelerometer at 100 Hz)",
    "aero.k_d": f"a circle at >= {MIN_HORIZONTAL_SPEED:g} m/s (1.5 m/s is better)",
    "aero.k_z": f"vertical steps or climbs at >= {MIN_VERTICAL_SPEED:g} m/s",
    "aero.body_drag": f"a circle at >= {MIN_BODY_DRAG_SPEED:g} m/s",
    "battery.voltage_start": "any flight logging pm.vbat",
    "battery.sag_rate": "any flight logging pm.vbat",
    "battery.compensated": f"a flight long enough for the battery to sag {MIN_VOLTAGE_SPAN:g} V",
    "mocap.latency": "motion, with the mocap pose and a lag-free reference (a recording's true state, "
                     "or the accelerometer)",
    "mocap.position_noise": "any flight with mocap frames",
    "mocap.rate": "mocap frames logged faster than they come",
    "mocap.dropout": "mocap frames logged faster than they come",
}
MOCAP_KEYS = ("mocap.latency", "mocap.position_noise", "mocap.rate", "mocap.dropout")
# What a centred difference of samples h apart averages a smooth signal's derivative over, as
# weights on the model's samples at -h, 0, h: a second difference the triangle of half-width h,
# a first difference over 2h the box.
TRIANGLE, BOX = (1 / 6, 4 / 6, 1 / 6), (0.25, 0.5, 0.25)


def fit_profile(logs: list[FlightData], base=None, mass: float | None = None) -> FitResult:
    """Identify what `logs` (one or more flights of one vehicle) hold of a profile's parameters.
    base: the profile (quadsim.profiles.as_profile: a name, file, dict or Profile; None is ideal)
    whose structure (architecture, estimator, mocap rate, radio) the logs were flown in and whose
    values stand for what they cannot identify. mass: the weighed take-off mass (kg), to tell the
    thrust coefficient from the mass. LogError when no log can be used for anything."""
    with threadpool_limits(1):  # small matrices: BLAS threads only wait on each other
        return _fit(logs, as_profile(base) or as_profile("ideal"), mass)


def _fit(logs: list[FlightData], base: Profile, mass: float | None) -> FitResult:
    vehicle = model_vehicle()
    problems: list[str] = []
    equations = []
    for data in logs:
        eq, lacking = _Equations.of(data, vehicle, base)
        problems += [f"{data.source}: {line}" for line in lacking]
        if eq is not None:
            equations.append(eq)
    estimates: dict[str, Estimate] = {}
    checks: dict[str, Estimate] = {}
    residuals: dict[str, float] = {}
    if equations:
        _dynamics(equations, vehicle, base, mass, estimates, checks, residuals)
    _battery(logs, base, estimates)
    _mocap(logs, base, estimates, residuals)
    if not any(e.identified for e in estimates.values()):
        raise LogError("; ".join(problems) or "the logs identify nothing")
    for key, how in MANOEUVRES.items():
        if key not in estimates:
            estimates[key] = Estimate(key, None, None, False, f"not in these logs; needs {how}")
    seconds = sum(float(eq.mask.sum()) * eq.h for eq in equations)
    return FitResult(estimates, checks, residuals, tuple(d.source for d in logs), tuple(problems), base, seconds,
                     mass)


class _Equations:
    """One log's equations: the measured side once, the model side for a given tau and n."""

    @classmethod
    def of(cls, data: FlightData, vehicle: Vehicle, base: Profile):
        """(the log's equations or None, what it lacks for them: lines)."""
        if data.rotor_commands is None:
            return None, ["no rotor commands (a recording's timeseries/rotor_commands, a cfclient log's "
                          "motor.m1..m4): the payload, motor and drag parameters need them"]
        if len(data) < 5 or not np.all(np.diff(data.time) > 0):
            return None, [f"{len(data)} rows on no increasing time base: too short to fit"]
        eq = cls(data, vehicle, base)
        if eq.mask.sum() * eq.h < MIN_AIRBORNE:
            return None, [f"{eq.mask.sum() * eq.h:.2f} s in the air (after {EDGE:g} s at each end of a stretch): "
                          f"a fit needs {MIN_AIRBORNE:g} s"]
        lacking = []
        if not eq.attitude_equation:
            lacking.append(f"{eq.rate:.0f} Hz: the attitude equation needs >= {ROTATIONAL_MIN_RATE:g} Hz (the "
                           "commands alias); the centre of mass comes from the mean moments, the motor lag "
                           + ("from the accelerometer" if data.specific_force is not None else "from the positions"))
        return eq, lacking

    def __init__(self, data: FlightData, vehicle: Vehicle, base: Profile):
        self.data, self.vehicle = data, vehicle
        h = self.h = data.period
        self.rate = 1.0 / h
        self.steps = data.steps
        self.attitude_equation = self.steps or self.rate >= ROTATIONAL_MIN_RATE
        n = len(data)
        rot = Rotation.from_quat(data.attitude[:, [1, 2, 3, 0]])
        self.R = rot.as_matrix()
        p = data.position
        rel = (rot[:-1].inv() * rot[1:]).as_rotvec() / h  # body rates over each interval
        self.w, self.wdot = np.zeros((n, 3)), np.zeros((n, 3))
        self.v, self.a = np.zeros((n, 3)), np.zeros((n, 3))
        self.rate_window = TRIANGLE  # the differencing of the attitude (or of a gyro) the model side is given
        if self.steps:  # MuJoCo's Euler step: v_k = (p_k - p_(k-1)) / h, a_k = (v_(k+1) - v_k) / h
            self.w[1:] = rel
            self.wdot[1:-1] = (rel[1:] - rel[:-1]) / h
            self.v[1:] = (p[1:] - p[:-1]) / h
            self.a[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) / (h * h)
        else:
            if data.body_rates is not None:
                self.w = data.body_rates.copy()
                self.wdot[1:-1] = (self.w[2:] - self.w[:-2]) / (2 * h)
                self.rate_window = BOX
            else:
                self.w[1:-1] = 0.5 * (rel[1:] + rel[:-1])
                self.wdot[1:-1] = (rel[1:] - rel[:-1]) / h
            self.v = data.velocity.copy() if data.velocity is not None else np.gradient(p, h, axis=0)
            self.a[1:-1] = (p[2:] - 2 * p[1:-1] + p[:-2]) / (h * h)
        self.specific = data.specific_force if not self.steps else None  # body frame, from an accelerometer
        self.u = data.rotor_commands
        self.voltage = data.battery
        self.v_ref = base.battery.voltage_full
        self.mask = _airborne(data, vehicle) & data.covered
        self.mask[:2], self.mask[-2:] = False, False
        self.mask &= _eroded(data.covered, int(round(EDGE / h)))
        self.cutoff = min(MAX_CUTOFF, CUTOFF_FRACTION * self.rate)
        self.sos = butter(4, self.cutoff / (0.5 * self.rate), output="sos")
        # Filtered, the rows are kept at 2.5 times the cutoff: more are the same information again.
        every = max(1, int(self.rate / (2.5 * self.cutoff)))
        self.rows = np.nonzero(self.mask)[0][::every]
        self.inflation = max(self.rate / every / (2.0 * self.cutoff), 1.0)  # kept rows per independent one
        self.ground = _ground_factor(data.position, self.R, vehicle, base) if base.aero.ground_effect else None
        self.v_body = np.einsum("nji,nj->ni", self.R, self.v)
        self.v_rotor = self.v_body[:, None, :] + np.cross(self.w[:, None, :], vehicle.rotor_positions[None, :, :])

    def filtered(self, x: np.ndarray) -> np.ndarray:
        """x (N, ...) low-passed along time, at the kept rows (M, ...)."""
        flat = sosfiltfilt(self.sos, x.reshape(len(x), -1), axis=0)[self.rows]
        return flat.reshape((len(self.rows),) + x.shape[1:])

    def window(self, x: np.ndarray, weights) -> np.ndarray:
        """The model side given the measured side's differencing window (none for exact steps)."""
        if self.steps:
            return x
        w0, w1, w2 = weights
        out = x.copy()
        out[1:-1] = w0 * x[:-2] + w1 * x[1:-1] + w2 * x[2:]
        return out

    def thrusts(self, tau: float, exponent: float) -> np.ndarray:
        """(N, 4) rotor thrusts (N) the motors deliver, at the model's thrust coefficient: the
        battery's factor on commands given before it (a cfclient log's are read at the voltage)."""
        u = self.u
        if self.voltage is not None and not self.data.battery_in_commands:
            # (V / V_full)^n of the command, and never more than full duty gives (a compensating
            # firmware's ceiling; an uncompensated one's commands stay under it anyway)
            ratio = (self.voltage / self.v_ref)[:, None]
            u = np.minimum(u * ratio ** exponent, self.vehicle.thrust_max * ratio ** 2)
        h = self.h
        alpha = math.exp(-h / tau)
        if self.steps:  # the actuator's exact filter on commands held for a step, one step behind
            b, a = [0.0, 1.0 - alpha], [1.0, -alpha]
        else:  # the exact first-order lag of commands linear between samples
            b0 = 1.0 - tau / h * (1.0 - alpha)
            b, a = [b0, 1.0 - alpha - b0], [1.0, -alpha]
        return lfilter(b, a, u - u[0], axis=0) + u[0]

    def translational_measured(self, com: np.ndarray) -> np.ndarray:
        """(3M,) the specific force of the centre of mass (`com`, body, m, from the logged point):
        world frame from the positions, body frame from an accelerometer."""
        lever = np.cross(self.wdot, com) + np.cross(self.w, np.cross(self.w, com))
        if self.specific is not None:  # an accelerometer: body frame, a sample each row, no differencing
            return self.filtered(self.specific + lever).reshape(-1)
        world = self.a + [0.0, 0.0, self.vehicle.gravity] + np.einsum("nij,nj->ni", self.R, lever)
        return self.filtered(world).reshape(-1)

    def lifted(self, T: np.ndarray) -> np.ndarray:
        """T with the ground effect's extra thrust (when the base profile has it)."""
        return T if self.ground is None else T * self.ground

    def translational(self, T: np.ndarray, body_drag: bool) -> np.ndarray:
        """(3M, k): what each linear parameter (1/m, k_d/m, k_z/m, d_x/m, d_y/m[, C_xy/m, C_z/m])
        makes of the specific force, in the frame of translational_measured."""
        omega = np.sqrt(np.maximum(T, 0.0) / self.vehicle.k_thrust)
        total = self.lifted(T).sum(axis=1)
        k = 7 if body_drag else 5
        columns = np.zeros((len(T), 3, k))
        columns[:, 2, 0] = total
        columns[:, :2, 1] = -np.einsum("nr,nrk->nk", omega, self.v_rotor[:, :, :2])
        columns[:, 2, 2] = -np.einsum("nr,nr->n", omega, self.v_rotor[:, :, 2])
        columns[:, 0, 3] = total
        columns[:, 1, 4] = total
        if body_drag:
            speed = np.linalg.norm(self.v_body, axis=1, keepdims=True)
            columns[:, :2, 5] = -speed * self.v_body[:, :2]
            columns[:, 2, 6] = -speed[:, 0] * self.v_body[:, 2]
        if self.specific is None:
            columns = self.window(np.einsum("nij,njk->nik", self.R, columns), TRIANGLE)
        return self.filtered(columns).reshape(-1, k)

    def rotational(self, T: np.ndarray, inertia: np.ndarray, k_z: float):
        """(measured (2M,), columns (2M, 3)): roll and pitch of J w' + w x J w less the inflow's
        moment, and what the rotational gain s', s' c_x and s' c_y make of it."""
        r = self.vehicle.rotor_positions
        omega = np.sqrt(np.maximum(T, 0.0) / self.vehicle.k_thrust)
        inflow = -k_z * omega * self.v_rotor[:, :, 2]  # each rotor's inflow force, along body z
        T = self.lifted(T)
        total = T.sum(axis=1)
        stack = np.zeros((len(T), 2, 4))
        stack[:, 0, 0], stack[:, 1, 0] = (r[:, 1] * T).sum(1), -(r[:, 0] * T).sum(1)
        stack[:, 1, 1], stack[:, 0, 2] = total, -total
        stack[:, 0, 3], stack[:, 1, 3] = (r[:, 1] * inflow).sum(1), -(r[:, 0] * inflow).sum(1)
        stack = self.filtered(self.window(stack, self.rate_window))
        measured = self.filtered((self.wdot * inertia + np.cross(self.w, self.w * inertia))[:, :2]) - stack[:, :, 3]
        return measured.reshape(-1), stack[:, :, :3].reshape(-1, 3)


def _ground_factor(position: np.ndarray, R: np.ndarray, vehicle: Vehicle, base: Profile) -> np.ndarray:
    """(N, 4) each rotor's thrust gain in ground effect (quadsim.physics.aero), the floor at z = 0."""
    heights = position[:, None, 2] + np.einsum("nj,rj->nr", R[:, 2, :], vehicle.rotor_positions)
    gain = np.vectorize(ground_effect_gain)(heights, base.aero.prop_radius, base.aero.ground_effect_coeff)
    return 1.0 + gain


def _airborne(data: FlightData, vehicle: Vehicle) -> np.ndarray:
    """(N,) rows in flight: the rotors hold at least half the model's weight and, when the log
    starts or ends on the floor, the vehicle is 0.2 m above it (out of the ground effect)."""
    flying = data.rotor_commands.sum(axis=1) > 0.5 * vehicle.weight
    if (~flying).any():
        floor = float(np.min(data.position[~flying, 2]))
        flying &= data.position[:, 2] > floor + 0.2
    return flying


def _eroded(mask: np.ndarray, k: int) -> np.ndarray:
    """`mask` with k rows dropped at each edge of each stretch of True (and the log's ends)."""
    if k <= 0:
        return mask.copy()
    padded = np.concatenate([[False], mask, [False]]).astype(int)
    counts = np.convolve(padded, np.ones(2 * k + 1, int), mode="same")[1:-1]
    return counts == 2 * k + 1


class _Solver:
    """The variable projection over every log: least_squares moves x = (log tau[, exponent]), each
    evaluation solves the linear parameters of both equations."""

    def __init__(self, equations, vehicle: Vehicle, exponent: float | None, com, inertia, weights, body_drag,
                 k_z: float):
        self.equations, self.vehicle = equations, vehicle
        self.fixed_exponent = exponent
        self.com, self.inertia, self.weights, self.body_drag, self.k_z = com, inertia, weights, body_drag, k_z
        self.measured = None  # the translational equation's measured side, for this centre of mass

    def exponent(self, x) -> float:
        return self.fixed_exponent if self.fixed_exponent is not None else float(x[1])

    def systems(self, x):
        tau, n = math.exp(x[0]), self.exponent(x)
        if self.measured is None:
            self.measured = np.concatenate([eq.translational_measured(self.com) for eq in self.equations])
        cols_t, rows_r, cols_r = [], [], []
        for eq in self.equations:
            T = eq.thrusts(tau, n)
            cols_t.append(eq.translational(T, self.body_drag))
            if eq.attitude_equation:
                b, A = eq.rotational(T, self.inertia, self.k_z)
                rows_r.append(b)
                cols_r.append(A)
        trans = (self.measured, np.vstack(cols_t))
        rot = (np.concatenate(rows_r), np.vstack(cols_r)) if rows_r else None
        return trans, rot

    def solve(self, x):
        """(theta_t, theta_r or None, residual_t, residual_r or None)."""
        trans, rot = self.systems(x)
        theta_t = np.linalg.lstsq(trans[1], trans[0], rcond=None)[0]
        res_t = trans[0] - trans[1] @ theta_t
        if rot is None:
            return theta_t, None, res_t, None
        theta_r = np.linalg.lstsq(rot[1], rot[0], rcond=None)[0]
        return theta_t, theta_r, res_t, rot[0] - rot[1] @ theta_r

    def residual(self, x) -> np.ndarray:
        _, _, res_t, res_r = self.solve(x)
        parts = [res_t / self.weights[0]]
        if res_r is not None:
            parts.append(res_r / self.weights[1])
        return np.concatenate(parts)

    def fit(self, x0, bounds, search: bool):
        """least_squares from x0, or (search) from the best of a coarse grid of tau."""
        start = x0
        if search:
            grid = [np.array([math.log(t), *x0[1:]]) for t in np.geomspace(*TAU_RANGE, 13)]
            start = min(grid, key=lambda x: float(np.sum(self.residual(x) ** 2)))
        return least_squares(self.residual, start, bounds=bounds, x_scale="jac", diff_step=1e-4)


def _dynamics(equations, vehicle: Vehicle, base: Profile, mass, estimates, checks, residuals) -> None:
    """The payload, motor lag, drag and centre of mass from the equations of motion, into `estimates`."""
    voltage_logs = [eq for eq in equations if eq.voltage is not None and not eq.data.battery_in_commands]
    fit_exponent = _voltage_span(voltage_logs) >= MIN_VOLTAGE_SPAN
    default_exponent = 0.0 if base.battery.compensated else 2.0
    speeds = np.concatenate([np.linalg.norm(eq.v[eq.mask][:, :2], axis=1) for eq in equations])
    climbs = np.concatenate([np.abs(eq.v[eq.mask][:, 2]) for eq in equations])
    horizontal, vertical = float(np.percentile(speeds, 95)), float(np.percentile(climbs, 95))
    body_drag = horizontal >= MIN_BODY_DRAG_SPEED
    inertia, com, weights, k_z = vehicle.inertia.copy(), np.zeros(3), (1.0, 1.0), 0.0
    x0 = np.array([math.log(0.02)] + ([2.0] if fit_exponent else []))
    bounds = ([math.log(TAU_RANGE[0])] + ([EXPONENT_RANGE[0]] if fit_exponent else []),
              [math.log(TAU_RANGE[1])] + ([EXPONENT_RANGE[1]] if fit_exponent else []))
    for i in range(2):  # reweight, and move the centre of mass, inertia and inflow to the last estimate
        solver = _Solver(equations, vehicle, None if fit_exponent else default_exponent, com, inertia, weights,
                         body_drag, k_z)
        result = solver.fit(x0, bounds, search=i == 0)
        x0 = result.x
        theta_t, theta_r, res_t, res_r = solver.solve(x0)
        weights = (_rms(res_t), 1.0 if res_r is None else _rms(res_r))
        k_z = float(theta_t[2] / theta_t[0])
        m_total = mass if mass is not None else 1.0 / theta_t[0]
        if theta_r is not None:
            com = np.array([theta_r[1] / theta_r[0], theta_r[2] / theta_r[0], 0.0])
        else:
            com = _static_offset(equations, math.exp(x0[0]), solver.exponent(x0))
        payload = max(m_total - vehicle.mass, 0.0)
        offset = com * m_total / payload if payload > 0 else np.zeros(3)
        inertia = vehicle.inertia + payload * (offset @ offset - offset ** 2) - m_total * (com @ com - com ** 2)
    solver = _Solver(equations, vehicle, None if fit_exponent else default_exponent, com, inertia, weights,
                     body_drag, k_z)
    result = solver.fit(x0, bounds, search=False)
    _report(solver, result, equations, vehicle, mass, fit_exponent, horizontal, vertical, body_drag,
            estimates, checks, residuals)


def _rms(x: np.ndarray) -> float:
    """The RMS of a residual (1 for none at all): the weight that gives its equation unit scale."""
    return float(np.sqrt(np.mean(x ** 2))) or 1.0


def _static_offset(equations, tau: float, exponent: float) -> np.ndarray:
    """The centre of mass (body, m; z 0) from the mean roll and pitch moments the rotors hold: in
    steady flight they balance its offset's moment."""
    moments, thrust = np.zeros(2), 0.0
    for eq in equations:
        T = eq.thrusts(tau, exponent)[eq.mask]
        r = eq.vehicle.rotor_positions
        moments += [(r[:, 1] * T).sum(), -(r[:, 0] * T).sum()]
        thrust += T.sum()
    return np.array([-moments[1] / thrust, moments[0] / thrust, 0.0])


def _covariance(solver: _Solver, result, equations):
    """(cov of x, theta_t, cov theta_t, theta_r, cov theta_r): the statistical covariances of the
    nonlinear and linear parameters, the linear ones including what x's uncertainty moves them."""
    inflation = max(eq.inflation for eq in equations)
    jac = result.jac
    dof = max(len(result.fun) - len(result.x), 1)
    s2 = float(np.sum(result.fun ** 2)) / dof
    cov_x = np.linalg.pinv(jac.T @ jac) * s2 * inflation
    (b_t, A_t), rot = solver.systems(result.x)
    theta_t, theta_r, res_t, res_r = solver.solve(result.x)

    def linear_cov(A, res):
        s2_lin = float(res @ res) / max(len(res) - A.shape[1], 1)
        return np.linalg.pinv(A.T @ A) * s2_lin * inflation

    cov_t = linear_cov(A_t, res_t)
    cov_r = linear_cov(rot[1], res_r) if rot is not None else None
    # What x's uncertainty moves the linear parameters by (finite differences of the inner solve).
    steps = np.sqrt(np.maximum(np.diag(cov_x), 0.0)) + 1e-9
    d_t, d_r = [], []
    for i, step in enumerate(steps):
        x = result.x.copy()
        x[i] += step
        t_i, r_i, _, _ = solver.solve(x)
        d_t.append((t_i - theta_t) / step)
        if theta_r is not None:
            d_r.append((r_i - theta_r) / step)
    D_t = np.column_stack(d_t)
    cov_t = cov_t + D_t @ cov_x @ D_t.T
    if theta_r is not None:
        D_r = np.column_stack(d_r)
        cov_r = cov_r + D_r @ cov_x @ D_r.T
    return cov_x, theta_t, cov_t, theta_r, cov_r, res_t, res_r


def _ratio(theta, cov, i: int, j: int) -> tuple[float, float]:
    """theta[i] / theta[j] and its standard error."""
    value = theta[i] / theta[j]
    grad = np.zeros(len(theta))
    grad[i], grad[j] = 1.0 / theta[j], -theta[i] / theta[j] ** 2
    return float(value), float(math.sqrt(max(grad @ cov @ grad, 0.0)))


def _report(solver, result, equations, vehicle, mass, fit_exponent, horizontal, vertical, body_drag,
            estimates, checks, residuals) -> None:
    cov_x, theta_t, cov_t, theta_r, cov_r, res_t, res_r = _covariance(solver, result, equations)
    seconds = sum(float(eq.mask.sum()) * eq.h for eq in equations)
    tau = math.exp(result.x[0])
    sigma_tau = tau * math.sqrt(max(cov_x[0, 0], 0.0))
    where = f"{seconds:.1f} s of flight in {len(equations)} log{'s' if len(equations) > 1 else ''}"
    residuals["translational equation, RMS of the specific force (N/kg)"] = float(np.sqrt(np.mean(res_t ** 2)))
    if res_r is not None:
        residuals["rotational equation, RMS of the roll and pitch moment (N m)"] = \
            float(np.sqrt(np.mean(res_r ** 2)))
    fit_note = f"fit: equation error over {where}"

    # Thrust over mass: the mass, or with the weighed mass the thrust coefficient.
    inv_m, sigma_inv = float(theta_t[0]), float(math.sqrt(max(cov_t[0, 0], 0.0)))
    if mass is None:
        m_total, sigma_m = 1.0 / inv_m, sigma_inv / inv_m ** 2
        scale, sigma_scale = 1.0, 0.0
        estimates["motors.thrust_scale"] = Estimate(
            "motors.thrust_scale", None, None, False,
            "not separable from the mass in flight: the model's thrust coefficient is taken (k_f of "
            "assets/crazyflie.xml); give the weighed take-off mass (--mass) to find it")
        how_mass = (f"{fit_note}: thrust over mass {inv_m:.5g} +- {sigma_inv:.2g} N/kg (of the model's rotor thrust), "
                    f"take-off mass {m_total * 1e3:.2f} g less the model's {vehicle.mass * 1e3:.1f} g")
    else:
        m_total, sigma_m = mass, 0.0
        scale, sigma_scale = mass * inv_m, mass * sigma_inv
        estimates["motors.thrust_scale"] = Estimate(
            "motors.thrust_scale", (scale,) * 4, (sigma_scale,) * 4, sigma_scale < 0.05,
            f"{fit_note}: thrust over the weighed {mass * 1e3:.2f} g, {inv_m:.5g} +- {sigma_inv:.2g} N/kg, "
            "is this fraction of the model's thrust coefficient (every rotor alike)")
        how_mass = f"the weighed take-off mass {mass * 1e3:.2f} g less the model's {vehicle.mass * 1e3:.1f} g"
    payload = m_total - vehicle.mass
    if payload < -max(3 * sigma_m, 1e-5) and mass is None:  # lighter than the model: more thrust a command
        scale, sigma_scale = vehicle.mass / m_total, vehicle.mass * sigma_m / m_total ** 2
        estimates["motors.thrust_scale"] = Estimate(
            "motors.thrust_scale", (scale,) * 4, (sigma_scale,) * 4, sigma_m < ABSOLUTE_LIMIT["payload.mass"],
            f"{how_mass}: lighter than the model, which a payload cannot be; in flight that is the same as this "
            "much more thrust a command (every rotor alike)")
        how_mass += "; lighter than the model: no payload, and the thrust scale carries it"
    estimates["payload.mass"] = Estimate("payload.mass", max(payload, 0.0), sigma_m,
                                         sigma_m < ABSOLUTE_LIMIT["payload.mass"], how_mass)
    estimates["motors.time_constant"] = Estimate(
        "motors.time_constant", tau, sigma_tau,
        sigma_tau < RELATIVE_LIMIT["motors.time_constant"] * tau and TAU_RANGE[0] * 1.01 < tau < TAU_RANGE[1] * 0.99,
        f"{fit_note}: the first-order lag that best relates the rotor commands to the "
        + ("attitude's accelerations" if res_r is not None else "accelerations")
        + ("" if sigma_tau < RELATIVE_LIMIT["motors.time_constant"] * tau
           else f"; not identified: needs {MANOEUVRES['motors.time_constant']}"))
    root = math.sqrt(scale)  # the drag columns use the model's rotor speeds: a thrust scale s makes them sqrt(s) faster
    for key, i, excited, needed in (("aero.k_d", 1, horizontal, MIN_HORIZONTAL_SPEED),
                                    ("aero.k_z", 2, vertical, MIN_VERTICAL_SPEED)):
        value, sigma = _ratio(theta_t, cov_t, i, 0)
        value, sigma = value * root / scale, sigma * root / scale
        ok = sigma < RELATIVE_LIMIT[key] * abs(value) and value > 0 and excited >= needed
        what = "horizontal" if key == "aero.k_d" else "vertical"
        estimates[key] = Estimate(key, max(value, 0.0), sigma, ok,
                                  f"{fit_note}, {what} speeds to {excited:.2f} m/s (95th percentile)" + (
                                      "" if ok else f"; not identified: needs {MANOEUVRES[key]}"))
    if body_drag:
        (cxy, s_xy), (cz, s_z) = _ratio(theta_t, cov_t, 5, 0), _ratio(theta_t, cov_t, 6, 0)
        cxy, s_xy, cz, s_z = cxy / scale, s_xy / scale, cz / scale, s_z / scale
        ok = max(s_xy, s_z) < ABSOLUTE_LIMIT["aero.body_drag"]
        estimates["aero.body_drag"] = Estimate("aero.body_drag", (max(cxy, 0.0), max(cxy, 0.0), max(cz, 0.0)),
                                               (s_xy, s_xy, s_z), ok, f"{fit_note}, speeds to {horizontal:.2f} m/s")
    else:
        estimates["aero.body_drag"] = Estimate(
            "aero.body_drag", None, None, False,
            f"not identified: speeds to {horizontal:.2f} m/s cannot tell parasitic drag (v^2) from rotor drag "
            f"(Omega v); needs {MANOEUVRES['aero.body_drag']}")
    for name, i in (("x", 3), ("y", 4)):
        value, sigma = _ratio(theta_t, cov_t, i, 0)
        checks[f"thrust axis tilt {name}"] = Estimate(f"thrust axis tilt {name}", value, sigma, True,
                                                      "body-frame horizontal thrust per unit thrust (rad): "
                                                      "a tilted mocap body frame or a bent rotor axis")
    # The static moment: the centre of mass.
    if theta_r is not None:
        (cx, s_cx), (cy, s_cy) = _ratio(theta_r, cov_r, 1, 0), _ratio(theta_r, cov_r, 2, 0)
        gain, s_gain = float(theta_r[0]), float(math.sqrt(max(cov_r[0, 0], 0.0)))
        checks["rotational gain"] = Estimate(
            "rotational gain", gain, s_gain, True,
            "the roll and pitch acceleration per commanded moment, as a fraction of the model's: the thrust "
            "coefficient over the inertia (1 when both are the model's)")
        how_com = f"{fit_note}: the static roll and pitch moments of the attitude equation"
    else:
        com = _static_offset(equations, tau, solver.exponent(result.x))
        cx, cy = float(com[0]), float(com[1])
        s_cx = s_cy = _static_sigma(equations, tau, solver.exponent(result.x))
        how_com = f"{fit_note}: the mean roll and pitch moments the rotors hold"
    offset_ok = max(s_cx, s_cy) < ABSOLUTE_LIMIT["payload.offset"]
    payload_kg = estimates["payload.mass"].value
    checks["centre of mass offset"] = Estimate("centre of mass offset", (cx, cy, 0.0), (s_cx, s_cy, 0.0), offset_ok,
                                               how_com + " (body frame, m from the model's centre)")
    if payload_kg > ABSOLUTE_LIMIT["payload.mass"] and math.hypot(cx, cy) * m_total / payload_kg <= MAX_PAYLOAD_OFFSET:
        k = m_total / payload_kg
        estimates["payload.offset"] = Estimate(
            "payload.offset", (cx * k, cy * k, 0.0), (s_cx * k, s_cy * k, 0.0), offset_ok,
            f"{how_com}: the centre of mass {cx * 1e3:.2f}, {cy * 1e3:.2f} mm from the model's, as the payload's "
            "offset (a pattern of weak rotors makes the same moments; the height is not identified)")
    else:
        arm2 = float(np.mean(np.sum(vehicle.rotor_positions[:, :2] ** 2, axis=1)))
        pattern = tuple(scale * (1.0 - (cx * r[0] + cy * r[1]) / arm2) for r in vehicle.rotor_positions)
        estimates["payload.offset"] = Estimate(
            "payload.offset", None, None, False,
            f"{how_com}: an offset of {cx * 1e3:.2f}, {cy * 1e3:.2f} mm, held by rotors of unequal thrust "
            f"(no payload to carry it)")
        if offset_ok and max(abs(cx), abs(cy)) > max(2 * max(s_cx, s_cy), MIN_STATIC_OFFSET):
            estimates["motors.thrust_scale"] = Estimate(
                "motors.thrust_scale", pattern, (sigma_scale,) * 4, True,
                f"{how_com}: rotors of these thrusts make the static moments of a centre of mass "
                f"{cx * 1e3:.2f}, {cy * 1e3:.2f} mm off (either is the same flight)")
    # The battery's exponent.
    if fit_exponent:
        n, s_n = float(result.x[1]), float(math.sqrt(max(cov_x[1, 1], 0.0)))
        ok = s_n < 0.6
        estimates["battery.compensated"] = Estimate(
            "battery.compensated", bool(n < 1.0), s_n, ok,
            f"{fit_note}: thrust goes with (V / V_full)^{n:.2f} +- {s_n:.2f} of the battery voltage "
            f"(2: not compensated, 0: compensated)")
    elif any(eq.voltage is not None and not eq.data.battery_in_commands for eq in equations):
        estimates["battery.compensated"] = Estimate(
            "battery.compensated", None, None, False,
            f"not identified: the battery voltage varies by {_voltage_span(equations):.3f} V; "
            f"needs {MANOEUVRES['battery.compensated']}")
    else:
        estimates["battery.compensated"] = Estimate(
            "battery.compensated", True, None, True,
            "assumed: a cfclient log's motor PWM, read through the firmware's thrust-voltage curve at pm.vbat, is "
            "the thrust a compensating firmware delivers for its command at any voltage (motors.c, "
            "CONFIG_ENABLE_THRUST_BAT_COMPENSATED); a firmware built without it needs the controller's thrust "
            "logged to tell")


def _static_sigma(equations, tau, exponent) -> float:
    """The standard error of the static offset, from the spread of its one-second means."""
    values = []
    for eq in equations:
        T = eq.thrusts(tau, exponent)
        r = eq.vehicle.rotor_positions
        per = max(int(round(1.0 / eq.h)), 1)
        idx = np.nonzero(eq.mask)[0]
        for start in range(0, len(idx) - per + 1, per):
            rows = idx[start:start + per]
            values.append(float((r[:, 1] * T[rows]).sum() / T[rows].sum()))
    return float(np.std(values) / math.sqrt(len(values))) if len(values) > 1 else float("inf")


def _voltage_span(equations) -> float:
    spans = [float(np.ptp(eq.voltage[eq.mask])) for eq in equations if eq.voltage is not None and eq.mask.any()]
    return max(spans, default=0.0)


def _battery(logs: list[FlightData], base: Profile, estimates) -> None:
    """voltage_start and sag_rate from the logged battery voltage: a line through it."""
    with_voltage = [d for d in logs if d.battery is not None and np.isfinite(d.battery).sum() >= 2]
    if not with_voltage:
        for key in ("battery.voltage_start", "battery.sag_rate"):
            estimates[key] = Estimate(key, None, None, False, f"not in these logs; needs {MANOEUVRES[key]}")
        return
    starts, slopes, s_starts, s_slopes = [], [], [], []
    for d in with_voltage:
        ok = np.isfinite(d.battery)
        t, v = d.time[ok], d.battery[ok]
        A = np.column_stack([np.ones_like(t), t - t[0]])
        coef, *_ = np.linalg.lstsq(A, v, rcond=None)
        res = v - A @ coef
        cov = np.linalg.pinv(A.T @ A) * float(res @ res) / max(len(v) - 2, 1)
        starts.append(coef[0])
        slopes.append(-coef[1])
        s_starts.append(math.sqrt(max(cov[0, 0], 0.0)))
        s_slopes.append(math.sqrt(max(cov[1, 1], 0.0)))
    k = len(with_voltage)
    how = f"a line through pm.vbat over {sum(d.duration for d in with_voltage):.1f} s in {k} log{'s' * (k > 1)}"
    spread = float(np.sqrt(np.sum(np.square(s_starts)))) / k + float(np.std(starts))
    estimates["battery.voltage_start"] = Estimate("battery.voltage_start", float(np.mean(starts)), spread, True,
                                                  how + (" (the mean of the logs' starts)" if k > 1 else ""))
    sag = float(np.mean(slopes))
    estimates["battery.sag_rate"] = Estimate("battery.sag_rate", max(sag, 0.0),
                                             float(np.sqrt(np.sum(np.square(s_slopes)))) / k, True, how)


def _mocap(logs: list[FlightData], base: Profile, estimates, residuals) -> None:
    """Latency, noise, rate and lost frames of the mocap frames a log holds."""
    found = []
    for d in logs:
        if d.mocap_position is None or np.isfinite(d.mocap_position).all(axis=1).sum() < 10:
            continue
        if d.truth:
            found.append(frames_against_truth(d))
        elif d.specific_force is not None:
            found.append(frames_against_accelerometer(d, base.mocap.rate))
    if not found:
        for key in MOCAP_KEYS:
            estimates[key] = Estimate(key, None, None, False, f"not in these logs; needs {MANOEUVRES[key]}")
        return
    for key in MOCAP_KEYS:
        parts = [f[key] for f in found if f.get(key) is not None and f[key].identified]
        if not parts:
            reasons = [f[key].how for f in found if f.get(key) is not None]
            estimates[key] = Estimate(key, None, None, False, reasons[0] if reasons else f"needs {MANOEUVRES[key]}")
            continue
        values = np.array([p.value for p in parts])
        sigmas = np.array([p.sigma for p in parts])
        estimates[key] = Estimate(key, float(values.mean()), float(np.sqrt(np.sum(sigmas ** 2))) / len(parts), True,
                                  parts[0].how + (f" (the mean of {len(parts)} logs)" if len(parts) > 1 else ""))
