"""The learning loop over LCM, the Drake way: ``scilc robot-sim`` is the
robot, ``scilc hardware`` the controller, as drake-franka-driver and a Drake
controller are on a lab's Panda. One module each: :mod:`.robot_sim`,
:mod:`.controller`, the trial protocol both speak (:mod:`.protocol`) and
:mod:`.lockstep` (both in one process).

**robot-sim** (:class:`~scilc_drake.hardware.robot_sim.RobotSim`): the scenario's arm (a MultibodyPlant from its
URDF), its simulated human pushing on the held point, and the driver's rules
(:class:`~scilc_drake.systems.panda_lcm_robot.SimulatedPandaDriver`): it publishes
``lcmt_panda_status`` at ``lcm.rate_hz`` stamped with the wall clock, the
external-torque estimate in the driver's sign with a noise model, and takes
``lcmt_panda_command`` in torque mode (mode and size checked, gravity added by
"the robot", an expired command replaced by the damping fallback; every
verdict counted). It announces the human's trials on ``lcm.trial_channel``, as
a lab's trigger (a button, a foot pedal) would.

**hardware** (:class:`~scilc_drake.hardware.controller.HardwareController`): status in, the human's force from
tau_ext (F_h = -(J^T)^+ tau_ext, low-passed), Simulation II's learning impedance
controller (:class:`~scilc_drake.systems.learning_controller.LearningImpedanceController`,
the same diagram), torques out without gravity, rate- and
torque-limited, stamped with the wall clock
(:class:`~scilc_drake.systems.panda_lcm.WallClockPandaCommandSender`); the
learning update between trials; the run folder, checkpoints and resume as
``scilc sim2`` writes them.

**The trial protocol** on ``lcm.trial_channel`` (``lcmt_drake_signal``: val =
[event, iteration, period_s]): the controller says ``ready`` i (its update is
done, the reference checked), the robot ``start`` i (with T_i, what a lab's
protocol announces; the controller plays it only when the scenario's period
knowledge says T_i is known) and ``end`` i; the controller ``done`` when it
has run its iterations. A ``udpm://`` URL without a multicast route is
refused before anything runs (:func:`~scilc_drake.hardware.protocol.check_bus`: LCM would lose every
message between the processes silently).

Both sides are generators (``RobotSim.steps``, ``HardwareController.steps``)
that yield after every driver tick: a process runs one to its end in real time
(Drake's Simulator paced at rate 1, idle ticks paced by sleep), and
:func:`~scilc_drake.hardware.lockstep.run_lockstep` runs both in one process over ``memq://``, alternating
tick by tick on a :class:`~scilc_drake.hardware.protocol.LockstepClock`: deterministic, as fast as the
machine, the same code.

What this does not guarantee: soft real time only (Python and Drake's
Simulator pacing, not a hard real-time loop; on a lab's Panda the driver keeps
the 1 kHz loop and its own safety), and the force is libfranka's estimate,
not a sensor's.
"""
