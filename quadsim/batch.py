"""`quadsim.batch` keeps working for code written before the simulation layer moved to quadsim.sim."""

from quadsim.sim.batch import BatchInterrupted, fly_batch

__all__ = ["BatchInterrupted", "fly_batch"]
