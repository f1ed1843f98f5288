"""The control layer: controllers and the command levels they return.

It owns the protocol a controller implements and its five command levels (protocol), the
built-in SE(3) law (se3), the firmware's Mellinger and PID (mellinger, pid, firmware), the
inner attitude and rate loops (inner), the mixer from wrench to rotor thrusts (mixer), a
command turned into rotor thrusts (actuation), the attitude conversions (rotation), loading a user's controller (plugins) and the
flat layouts its compiled law reads (layout). It imports quadsim.world (the vehicle) and
quadsim.planning (feasibility limits) only.
"""

from quadsim.control.protocol import (CTBR, Controller, Reference, RotorSpeeds, RotorThrusts, State, ThrustAttitude,
                                      ThrustMoments)

__all__ = ["Controller", "State", "Reference", "RotorThrusts", "RotorSpeeds", "ThrustMoments", "CTBR",
           "ThrustAttitude"]
