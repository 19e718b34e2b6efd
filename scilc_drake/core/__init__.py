"""The core: pure NumPy (no Drake), so it runs on logged data.

ilc/ (mapping eq. 19, learning eq. 22-27, periods, warps, phase), the run
files (results), paths (trajectories, task_space), input checks (errors,
files, yaml_safety).
"""
