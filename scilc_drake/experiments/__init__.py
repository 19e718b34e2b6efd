"""Experiments: scenarios (plain data) and the trial loop that runs a Drake
diagram per iteration (experiment, tracking, sim1, sim2)."""
