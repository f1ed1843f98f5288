"""Calibration against flight logs: read a log (a quadsim recording or the CSV files cfclient
writes), identify the parameters a profile holds from it, compare two flights, and the
excitation trajectory a user flies to collect a log that identifies everything.

    read_log("flight.rrd")                     a log as FlightData (logs, cfclient)
    fit_profile([data], base=["lab"])          what the logs identify, with uncertainties (identify)
    write_fitted_profile(result, path, base)   as a profile file --profile flies (fitted)
    compare_flights(a, b)                      per-axis differences, Table I errors, time shift (compare)
    excitation_trajectory()                    hover, steps and a circle in 14 s (excite)

It imports the layers up to quadsim.record; the CLI sits above it.
"""

from quadsim.fit.compare import compare_flights
from quadsim.fit.data import FlightData, LogError
from quadsim.fit.excite import excitation_trajectory
from quadsim.fit.fitted import write_fitted_profile
from quadsim.fit.identify import fit_profile
from quadsim.fit.logs import read_log

__all__ = ["FlightData", "LogError", "read_log", "fit_profile", "write_fitted_profile", "compare_flights",
           "excitation_trajectory"]
