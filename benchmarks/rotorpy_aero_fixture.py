"""Write tests/data/rotorpy_aero.json: RotorPy 3.0's rotor drag, induced inflow and parasitic drag
for seeded random states, the reference quadsim.physics.aero is tested against.

    pip install 'rotorpy>=3,<4'          # any venv: this script needs only rotorpy and numpy
    python benchmarks/rotorpy_aero_fixture.py

The aerodynamic wrench is RotorPy's `Multirotor.compute_body_wrench` with aero on minus the
same call with aero off (which leaves the rotor thrusts and yaw torques), on RotorPy's own
Crazyflie parameters with random parasitic-drag coefficients.
"""

from __future__ import annotations

import copy
import json
from importlib.metadata import version
from pathlib import Path

import numpy as np
from rotorpy.vehicles.crazyflie_params import quad_params
from rotorpy.vehicles.multirotor import Multirotor
from scipy.spatial.transform import Rotation

OUT = Path(__file__).resolve().parent.parent / "tests" / "data" / "rotorpy_aero.json"


def main(n: int = 50, seed: int = 12) -> None:
    rng = np.random.default_rng(seed)
    cases = []
    for _ in range(n):
        params = copy.deepcopy(quad_params)
        params["c_Dx"], params["c_Dy"], params["c_Dz"] = rng.uniform(0, 1e-2, 3)
        on = Multirotor(params, aero=True)
        off = Multirotor(params, aero=False)
        rot = Rotation.random(random_state=rng)
        v, wind = rng.normal(0, 3, 3), rng.normal(0, 3, 3)
        w, speeds = rng.normal(0, 5, 3), rng.uniform(0, 2500, 4)
        R = rot.as_matrix()
        airspeed = R.T @ (v - wind)
        f1, m1 = on.compute_body_wrench(w, speeds, airspeed)
        f0, m0 = off.compute_body_wrench(w, speeds, airspeed)
        cases.append({
            "rotation": R.flatten().tolist(), "velocity": v.tolist(), "wind": wind.tolist(),
            "body_rates": w.tolist(), "rotor_speeds": speeds.tolist(),
            "rotor_positions": on.rotor_geometry.tolist(), "k_d": on.k_d, "k_z": on.k_z,
            "body_drag": [params["c_Dx"], params["c_Dy"], params["c_Dz"]],
            "force": (f1 - f0).tolist(), "moment": (m1 - m0).tolist()})
    OUT.write_text(json.dumps({"rotorpy": version("rotorpy"), "seed": seed, "cases": cases}, indent=1) + "\n")
    print(f"wrote {len(cases)} cases to {OUT}")


if __name__ == "__main__":
    main()
