"""The experiment harness: everything that turns a suite into results.

suite (loading and validating suite files), pipeline (training trials and evaluation jobs, for
`run` and `transfer` alike), training (the off-policy loop and the agent loader), evaluation (the
episode runner), aggregate (records -> tables, the transfer summary), rundir (locks,
fingerprints, atomic writes), executor (local processes or Ray), stats, progress, report (the
only place that plots) and parity (the cross-engine measurement). The simulator-agnostic core --
spec, backend, camera, grasp, primitives, tasks, env, objects -- lives one level up and imports
nothing from here.
"""
