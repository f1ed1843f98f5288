"""Controllers and the command levels they return (quadsim.control.protocol)."""

from quadsim.control.protocol import CTBR, Controller, Reference, RotorSpeeds, RotorThrusts, State, ThrustAttitude, \
    ThrustMoments

__all__ = ["Controller", "State", "Reference", "RotorThrusts", "RotorSpeeds", "ThrustMoments", "CTBR",
           "ThrustAttitude"]
