"""The planning layer: from a World to a Trajectory the simulator tracks.

It owns the occupancy grid (occupancy), A* (astar), pruning to waypoints (waypoints), segment
times (timing, allocation), minimum-snap polynomials (minsnap, polynomial), feasibility against
the vehicle's limits (feasibility), the collision check and repair of a trajectory (safety,
clearance, robust), a user's planner (plugin), the Crazyflie polynomial CSV (export), the
Trajectory protocol with its simple references (trajectory), and `plan`, the pipeline of them
all (pipeline). It imports quadsim.world and the bottom modules (errors, limits) only.
"""
