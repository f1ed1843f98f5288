"""cflib.crazyflie.syncCrazyflie: the `with SyncCrazyflie(uri, cf=Crazyflie()) as scf:` pattern."""

from __future__ import annotations

from quadsim.commander.cflib.crazyflie import Crazyflie


class SyncCrazyflie:
    """cflib's SyncCrazyflie: open_link() connects its Crazyflie (`cf`) to the simulated
    vehicle and returns at once (there are no TOCs to download); `with` opens and closes it."""

    def __init__(self, link_uri: str, cf: Crazyflie | None = None):
        self.cf = cf if cf else Crazyflie()
        self._link_uri = link_uri
        self._is_link_open = False

    def open_link(self) -> None:
        if self._is_link_open:
            raise Exception("Link already open")
        self.cf.open_link(self._link_uri)
        self._is_link_open = True

    def wait_for_params(self) -> None:
        """The parameters are there at once in simulation."""

    def __enter__(self):
        self.open_link()
        return self

    def close_link(self) -> None:
        if self._is_link_open:
            self.cf.close_link()
            self._is_link_open = False

    def __exit__(self, exc_type, exc_val, exc_tb):
        self.close_link()

    def is_link_open(self) -> bool:
        return self._is_link_open

    def is_params_updated(self) -> bool:
        return self._is_link_open
