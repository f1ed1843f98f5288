"""The record layer: what a flight leaves behind, read from its quadsim.sim.flightlog.

It owns the rerun recordings (recording), reading them back and opening a viewer (replay), a
flight streamed as it is flown (live), the report's figures as PNGs (plots) and the figures
of merit, Table I among them (metrics). It imports the layers below it: world, planning,
control, profiles, physics and sim. rerun and matplotlib load on first use.
"""
