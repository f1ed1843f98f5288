"""cflib.crazyflie: the Crazyflie client. Once its link is open, its param, log, mem,
high_level_commander and supervisor are the simulated vehicle's (quadsim.commander.crazyflie)."""

from __future__ import annotations

from quadsim.commander.cflib import crtp
from quadsim.commander.telemetry import Caller
from quadsim.errors import QuadsimError

_PARTS = ("param", "log", "mem", "high_level_commander", "supervisor", "platform", "upload_trajectory")


class Crazyflie:
    """cflib's Crazyflie: open_link(uri) connects it (its connected, fully_connected callbacks
    are called), close_link() disconnects it; the caches are not needed in simulation."""

    def __init__(self, link=None, ro_cache=None, rw_cache=None):
        self.disconnected, self.connection_lost = Caller(), Caller()
        self.link_established, self.connection_requested = Caller(), Caller()
        self.connected, self.fully_connected = Caller(), Caller()
        self.connection_failed, self.disconnected_link_error = Caller(), Caller()
        self.link, self.link_uri = None, ""
        self.vehicle = None

    def open_link(self, link_uri: str) -> None:
        self.connection_requested.call(link_uri)
        self.vehicle = crtp.link_to(link_uri)
        self.link, self.link_uri = link_uri, link_uri
        self.vehicle.links_opened += 1
        for callers in (self.link_established, self.connected, self.fully_connected):
            callers.call(link_uri)

    def close_link(self) -> None:
        if self.vehicle is not None:
            uri, self.vehicle, self.link = self.link_uri, None, None
            self.disconnected.call(uri)

    def is_connected(self) -> bool:
        return self.vehicle is not None

    def __getattr__(self, name):
        if name in _PARTS:
            if self.vehicle is None:
                raise QuadsimError(f"Crazyflie.{name}: not connected; open a link first (SyncCrazyflie(uri, cf=cf) "
                                   "or cf.open_link(uri)), as cflib needs")
            return getattr(self.vehicle, name)
        if name != "vehicle" and self.__dict__.get("vehicle") is not None:
            return getattr(self.vehicle, name)  # its own words for what is not simulated
        raise AttributeError(f"Crazyflie has no attribute {name!r}")
