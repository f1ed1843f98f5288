"""cflib's modules, as far as lab scripts use them, on the simulated Crazyflie.

`quadsim run` makes `import cflib...` resolve to these modules while the script runs (they
mirror cflib's module paths: cflib.crtp, cflib.crazyflie, cflib.crazyflie.log, .mem,
.syncCrazyflie, .syncLogger, .high_level_commander, cflib.utils.uri_helper, .callbacks,
.reset_estimator), so a script written for cflib runs unchanged; a script may also import them
as `quadsim.commander.cflib...` itself. Any URI connects to the run's one simulated vehicle
(cflib.crtp). Classes and signatures follow cflib 0.1 (its Crazyflie, SyncCrazyflie,
SyncLogger, LogConfig, Poly4D, MemoryElement); what the simulation cannot mean (the low-level
commander, localization, a second vehicle) is an error that says so.
"""
