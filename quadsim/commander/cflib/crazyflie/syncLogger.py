"""cflib.crazyflie.syncLogger: log entries as an iterator; waiting for the next one advances
simulated time to it."""

from __future__ import annotations

from collections import deque

from quadsim.commander.cflib.crazyflie.syncCrazyflie import SyncCrazyflie


class SyncLogger:
    """cflib's SyncLogger over one LogConfig or a list: `with SyncLogger(scf, config) as logger:
    for timestamp, data, config in logger: ...`. The iteration ends (StopIteration) when it is
    disconnected or the flight has ended (nothing is sent any more)."""

    DISCONNECT_EVENT = "DISCONNECT_EVENT"

    def __init__(self, crazyflie, log_config):
        self._cf = crazyflie.cf if isinstance(crazyflie, SyncCrazyflie) else crazyflie
        self._log_config = log_config if isinstance(log_config, list) else [log_config]
        self._queue: deque = deque()
        self._is_connected = False

    def connect(self) -> None:
        if self._is_connected:
            raise Exception("Already connected")
        for config in self._log_config:
            self._cf.log.add_config(config)
            config.data_received_cb.add_callback(self._log_callback)
            config.start()
        self._is_connected = True

    def disconnect(self) -> None:
        if self._is_connected:
            for config in self._log_config:
                config.stop()
                config.delete()
                config.data_received_cb.remove_callback(self._log_callback)
            self._is_connected = False

    def is_connected(self) -> bool:
        return self._is_connected

    def __iter__(self):
        return self

    def next(self):
        return self.__next__()

    def __next__(self):
        if not self._is_connected:
            raise StopIteration
        while not self._queue:
            if not self._cf.log.wait():  # simulated time to the next entry; False: the flight is over
                raise StopIteration
        return self._queue.popleft()

    def __enter__(self):
        self.connect()
        return self

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.disconnect()
        self._queue.clear()

    def _log_callback(self, ts, data, logblock) -> None:
        self._queue.append((ts, data, logblock))
