"""cflib.crtp: the radio. In simulation every URI reaches the one vehicle of the run (`air`),
so `init_drivers()` has nothing to do."""

from __future__ import annotations

import contextlib

from quadsim.errors import QuadsimError

_air: list = []  # the SimCrazyflie the links reach while a script runs (quadsim.commander.run_script)
_linked: list = []  # the URI its first link used


@contextlib.contextmanager
def air(vehicle):
    """Links opened inside reach `vehicle` (a SimCrazyflie)."""
    _air.append(vehicle)
    try:
        yield vehicle
    finally:
        _air.remove(vehicle)
        _linked.clear()


def link_to(uri: str):
    """The simulated vehicle a link to `uri` reaches: one vehicle a run, any URI, the same one each time."""
    if not _air:
        raise QuadsimError(f"{uri}: no simulated Crazyflie to connect to; run the script with 'quadsim run'")
    if _linked and _linked[0] != uri:
        raise QuadsimError(f"{uri}: quadsim run simulates one Crazyflie, already linked as {_linked[0]}")
    _linked[:] = [uri]
    return _air[-1]


def init_drivers(enable_debug_driver=False, enable_serial_driver=False) -> None:
    """Nothing to set up: the simulated radio is always there."""


def scan_interfaces(address=None) -> list:
    """The simulated vehicle's URI, as cflib lists what it finds."""
    return [["radio://0/80/2M/E7E7E7E7E7", ""]] if _air else []
