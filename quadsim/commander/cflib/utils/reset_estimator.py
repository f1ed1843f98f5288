"""cflib.utils.reset_estimator: reset the Kalman filter, then wait until it has converged, as
cflib's does: kalman.resetEstimation set and cleared 0.1 s apart, then kalman.varPX/PY/PZ logged
every 500 ms until each has varied by less than 0.001 over the last 10 entries (5 s of
simulated time on the floor at least)."""

from __future__ import annotations

import time

from quadsim.commander.cflib.crazyflie.syncCrazyflie import SyncCrazyflie
from quadsim.commander.cflib.crazyflie.syncLogger import SyncLogger
from quadsim.commander.telemetry import LogConfig

_HISTORY, _THRESHOLD = 10, 0.001


def reset_estimator(crazyflie) -> None:
    cf = crazyflie.cf if isinstance(crazyflie, SyncCrazyflie) else crazyflie
    cf.param.set_value("kalman.resetEstimation", "1")
    time.sleep(0.1)
    cf.param.set_value("kalman.resetEstimation", "0")
    config = LogConfig(name="Kalman Variance", period_in_ms=500)
    names = ("kalman.varPX", "kalman.varPY", "kalman.varPZ")
    for name in names:
        config.add_variable(name, "float")
    history = {name: [1000.0] * _HISTORY for name in names}
    with SyncLogger(cf, config) as logger:
        for _, data, _ in logger:
            for name in names:
                history[name] = history[name][1:] + [data[name]]
            if all(max(h) - min(h) < _THRESHOLD for h in history.values()):
                break
