"""The physics a profile adds to MuJoCo's: motors, battery and payload (actuation), rotor and
body drag with ground effect (aero), and steady, gusting and turbulent wind (wind).

Each model reads its parameters from quadsim.profiles.schema and acts on a compiled model
or on the forces applied each step. It imports quadsim.world and quadsim.profiles only.
"""
