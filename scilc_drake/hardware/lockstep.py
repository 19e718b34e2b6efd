"""``scilc hardware --with-robot-sim``: both programs in one process.

:func:`run_lockstep` runs :class:`~scilc_drake.hardware.controller.HardwareController`
against :class:`~scilc_drake.hardware.robot_sim.RobotSim` over ``memq://``,
alternating tick by tick on a
:class:`~scilc_drake.hardware.protocol.LockstepClock`: both are generators that
yield after every driver tick, so one process runs them in turn,
deterministic, as fast as the machine, the same code.
"""

from __future__ import annotations

import copy

from scilc_drake.experiments.run_folder import Checkpoint
from scilc_drake.experiments.scenarios import Sim2Settings, dump_scenario
from scilc_drake.hardware.controller import HardwareController
from scilc_drake.hardware.protocol import LockstepClock, open_lcm
from scilc_drake.hardware.robot_sim import RobotSim


def run_lockstep(
    settings: Sim2Settings,
    iterations: int | None = None,
    out=None,
    force: bool = False,
    resume: Checkpoint | None = None,
    url: str = "memq://",
    progress=None,
) -> tuple[HardwareController, RobotSim]:
    """scilc hardware against scilc robot-sim in one process over ``memq://``,
    one driver tick of each per round (see the module docstring);
    ``progress``: called with each iteration's record."""
    scenario_yaml = dump_scenario(settings)  # as given: its own bus, not memq://
    settings = copy.deepcopy(settings)
    settings.lcm.url = url
    settings.iterations = iterations or settings.iterations
    lcm = open_lcm(url)
    clock = LockstepClock(1.0 / settings.lcm.rate_hz)
    robot = RobotSim(settings, lcm, clock, iterations)
    hardware = HardwareController(
        settings, lcm, clock, iterations, out, resume, force, scenario_yaml
    )
    try:
        robot_steps, hardware_steps = robot.steps(), hardware.steps()
        robot_running = hardware_running = True
        shown = len(hardware.checkpoint.summary["iterations"])
        while hardware_running:
            if robot_running:
                robot_running = next(robot_steps, StopIteration) is not StopIteration
            hardware_running = next(hardware_steps, StopIteration) is not StopIteration
            clock.advance()
            records = hardware.checkpoint.summary["iterations"]
            if progress is not None and len(records) > shown:
                progress(records[shown])
                shown += 1
    finally:
        hardware.finish()
    return hardware, robot
