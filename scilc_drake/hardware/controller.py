"""``scilc hardware``: the learning impedance controller against a Panda over LCM.

Status in, the human's force from tau_ext (F_h = -(J^T)^+ tau_ext,
low-passed), Simulation II's
:class:`~scilc_drake.systems.learning_controller.LearningImpedanceController`
(the same diagram as ``scilc sim2``'s, its force filter held over each tick),
torques out without gravity, rate- and torque-limited, stamped with the wall
clock (:class:`~scilc_drake.systems.panda_lcm.WallClockPandaCommandSender`);
the learning update between trials, the trials announced on the trial channel
(:mod:`scilc_drake.hardware.protocol`); the run folder, checkpoints and
resume as ``scilc sim2`` writes them.

What this does not guarantee: soft real time only (Python and Drake's
Simulator pacing, not a hard real-time loop; on a lab's Panda the driver keeps
the 1 kHz loop and its own safety), and the force is libfranka's estimate,
not a sensor's.
"""

from __future__ import annotations

import gc
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
from drake import lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import LcmPublisherSystem
from pydrake.systems.primitives import Multiplexer

from scilc_drake.core.errors import InputError
from scilc_drake.core.results import error_metrics, iteration_key
from scilc_drake.experiments.builders import add_loggers
from scilc_drake.experiments.checks import MIN_PERIOD_S
from scilc_drake.experiments.experiment import PHASE, PLAYED, read_log
from scilc_drake.experiments.run_folder import Checkpoint, RunWriter
from scilc_drake.experiments.scenarios import Sim2Settings, dump_scenario
from scilc_drake.experiments.sim2 import (
    add_arm,
    check_reachable,
    end_effector_positions,
    joint_limit_violation,
    make_learning_controller,
)
from scilc_drake.hardware.protocol import (
    LcmRobotError,
    TrialChannel,
    UdpmChannelReader,
    check_lcm_settings,
    drain,
    pause_collector,
    resume_collector,
)
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.panda_lcm import WallClockPandaCommandSender
from scilc_drake.systems.panda_lcm_controller import (
    ExternalForceEstimate,
    NonFiniteCommandError,
    PandaStatusSource,
    StatusMailbox,
    TorqueCommand,
)

# the first 8 bytes of every encoded lcmt_panda_status
STATUS_FINGERPRINT = lcmt_panda_status._get_packed_fingerprint()
# the learned reference is checked at this many points before it is played
REFERENCE_CHECK_POINTS = 41
# the controller's poll of the bus while it waits for its next tick (s)
PACING_POLL_S = 1e-4
# while it waits for a trial's 'start', the controller says 'ready' again this
# often: a robot (or robot-sim) that subscribed after the first one was sent
# would otherwise wait for it forever (LCM keeps no message for a late reader;
# the robot ignores a 'ready' for a trial it has run)
READY_REPEAT_S = 0.5
# an announced period above this many times Td is not one of the task's
MAX_PERIOD_FACTOR = 3.0
# a trial that has not ended after this many times its announced period stops
TRIAL_LENGTH_FACTOR = 3.0

# a trial logs at most this many samples (the learner's and the loggers')
MAX_SAMPLES_PER_TRIAL = 2_000_000


def _check_samples(settings: Sim2Settings) -> None:
    """The samples a trial can log, bounded before anything is allocated."""
    longest_s = (
        TRIAL_LENGTH_FACTOR * MAX_PERIOD_FACTOR * settings.periods.desired_period_s
    )
    period_s = settings.ilc.sample_period_s or 1.0 / settings.lcm.rate_hz
    samples = longest_s / period_s
    if samples > MAX_SAMPLES_PER_TRIAL:
        raise InputError(
            f"a trial of up to {longest_s:g} s (3 x 3 Td) sampled every "
            f"{period_s:g} s would log {samples:.3g} samples, more than "
            f"{MAX_SAMPLES_PER_TRIAL:.0e}: raise ilc.sample_period_s or lower "
            "lcm.rate_hz"
        )


class _StampRecorder:
    """The command sender's clock, keeping the stamps (the command period's jitter)."""

    def __init__(self, clock):
        self._clock = clock
        self.stamps: list[int] = []

    def __call__(self) -> int:
        stamp = self._clock.us()
        self.stamps.append(stamp)
        return stamp


@dataclass
class HardwareTiming:
    """A trial's loop as the controller saw it."""

    status_received: int = 0
    wall_s: float = 0.0
    command_stamps: list = field(default_factory=list)

    def record(self, period_s: float, saturations: int, lockstep: bool) -> dict:
        """The trial's loop figures; in lockstep the wall-clock ones are None
        (the rounds are the time: nothing was measured)."""
        intervals = np.diff(np.asarray(self.command_stamps, dtype=float)) * 1e-3
        measured = not lockstep and intervals.size > 0 and self.wall_s > 0
        figures = {
            "status_rate_hz": self.status_received / (self.wall_s or period_s),
            "realtime_rate": period_s / self.wall_s if measured else None,
            "statuses_received": int(self.status_received),
            "commands_sent": len(self.command_stamps),
            "torque_limited_ticks": int(saturations),
        }
        for name, reduce in (("mean", np.mean), ("std", np.std), ("max", np.max)):
            figures[f"command_period_ms_{name}"] = (
                float(reduce(intervals)) if measured else None
            )
        return figures


class HardwareController:
    """Simulation II's learning impedance controller against a Panda over LCM.

    Its diagram: the status (``status``, checked by a StatusMailbox) -> [q; v]
    and F_h from tau_ext (``force_estimate``) -> ``learning_controller`` (a
    :class:`~scilc_drake.systems.learning_controller.LearningImpedanceController`,
    its force filter held over each tick) -> ``torque_command`` (gravity
    removed, rate and torque limited) -> the wall-clock command sender and
    publisher. :meth:`steps` runs the trials (see :mod:`scilc_drake.hardware`).

    Args:
        settings: the scenario (its gains, learning and ``lcm`` block).
        lcm: the bus.
        clock: :class:`~scilc_drake.hardware.protocol.WallClock` (a process) or
            :class:`~scilc_drake.hardware.protocol.LockstepClock`.
        iterations: the last iteration to run (default: the scenario's).
        out: the run folder (None: nothing written).
        resume: a Checkpoint to continue.
        force: replace another run in ``out``.
        scenario_yaml: the scenario.yaml to write (default: ``settings``'; a
            lockstep run writes the scenario as given, not its memq:// bus).
    """

    def __init__(
        self,
        settings: Sim2Settings,
        lcm: DrakeLcm,
        clock,
        iterations: int | None = None,
        out=None,
        resume: Checkpoint | None = None,
        force: bool = False,
        scenario_yaml: str | None = None,
    ):
        settings.validate()
        self.settings, self.lcm, self.clock = settings, lcm, clock
        spec = settings.lcm
        self.tick_s = tick = 1.0 / spec.rate_hz
        self.last_iteration = iterations or settings.iterations
        plant = MultibodyPlant(0.0)  # the controller's model of the arm
        self.robot, kinematics = add_arm(settings, plant)
        num_joints = plant.num_velocities()
        check_lcm_settings(settings, num_joints)
        _check_samples(settings)
        self.plant, self.kinematics = plant, kinematics
        builder = DiagramBuilder()
        # the status, checked (StatusMailbox) and set in by the trial loop
        self.status = receiver = builder.AddNamedSystem(
            "status", PandaStatusSource(num_joints)
        )
        self.mailbox = StatusMailbox(num_joints, clock.monotonic)
        state = builder.AddNamedSystem("state", Multiplexer([num_joints, num_joints]))
        force_estimate = builder.AddNamedSystem(
            "force_estimate",
            ExternalForceEstimate(
                ArmKinematics(
                    plant,
                    self.robot.end_effector,
                    settings.task_space,
                    self.robot.end_effector_offset_m,
                ),
                spec.force_filter_cutoff_hz,
                tick,
            ),
        )
        # the learning impedance controller of scilc sim2, its force filter
        # held over each tick
        self.learning_controller = controller = builder.AddNamedSystem(
            "learning_controller",
            make_learning_controller(
                settings, self.robot, kinematics, force_filter_period_s=tick
            ),
        )
        self.learner = controller.learner()
        self.phase_estimator = controller.phase_estimator()
        self.command = builder.AddNamedSystem(
            "torque_command",
            TorqueCommand(
                plant, spec.torque_limits_nm, spec.torque_rate_limit_nm_per_s, tick
            ),
        )
        self.stamps = _StampRecorder(clock)
        sender = builder.AddNamedSystem(
            "command_sender", WallClockPandaCommandSender(num_joints, self.stamps)
        )
        self.command_out = builder.AddNamedSystem(
            "command_publisher",
            LcmPublisherSystem.Make(
                spec.command_channel,
                lcmt_panda_command,
                lcm,
                publish_period=tick,
                use_cpp_serializer=False,
            ),
        )
        connect = builder.Connect
        positions = receiver.GetOutputPort("position_measured")
        connect(positions, state.get_input_port(0))
        connect(receiver.GetOutputPort("velocity_measured"), state.get_input_port(1))
        connect(positions, force_estimate.GetInputPort("position_measured"))
        connect(
            receiver.GetOutputPort("torque_external"),
            force_estimate.GetInputPort("torque_external"),
        )
        connect(state.get_output_port(), controller.GetInputPort("estimated_state"))
        connect(
            force_estimate.GetOutputPort("force"),
            controller.GetInputPort("interaction_force"),
        )
        connect(
            force_estimate.GetOutputPort("force_rate"),
            controller.GetInputPort("interaction_force_rate"),
        )
        connect(
            controller.GetOutputPort("generalized_force"),
            self.command.GetInputPort("generalized_force"),
        )
        connect(positions, self.command.GetInputPort("position_measured"))
        connect(self.command.get_output_port(), sender.get_input_port())
        connect(sender.get_output_port(), self.command_out.get_input_port())
        self.loggers = add_loggers(
            settings,
            builder,
            {
                "state": state.get_output_port(),
                "measured_force": force_estimate.GetOutputPort("force"),
                **(
                    {}
                    if self.phase_estimator is None
                    else {PHASE: controller.GetOutputPort("phase")}
                ),
            },
        )
        self.force_estimate = force_estimate
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.start_positions = check_reachable(settings, kinematics)
        controller.set_nominal_posture(
            controller.GetMyMutableContextFromRoot(
                self.simulator.get_mutable_context()
            ),
            self.start_positions,
        )
        self.channel = TrialChannel(lcm, spec.trial_channel, clock)
        # over UDP every status is read from the socket by a thread (a Drake
        # subscription keeps only the latest message: under load 17 % of
        # the statuses were lost between two ticks); memq:// in-process
        self._status_reader = None
        self._latest_status_bytes: bytes | None = None
        self._statuses_received = 0
        bus_url = lcm.get_lcm_url()  # the bus itself (a test's memq://)
        if bus_url.startswith("udpm://"):
            self._status_reader = UdpmChannelReader(
                bus_url, spec.status_channel, self._on_status
            )
        else:
            lcm.Subscribe(spec.status_channel, self._on_status)
        header = {
            "simulation": "hardware",
            "law": settings.ilc.law_name,
            "method": settings.ilc.method,
            "period_knowledge": settings.knowledge().name,
            "lcm_url": spec.url,
            "rate_hz": spec.rate_hz,
            "error_source": "estimated: X_h = X + Kh^-1 F_h (the scenario's human "
            "stiffness; the robot does not see the human's path)",
            "task_space": settings.task.space,
            "joints": list(self.robot.joint_names),
        }
        self.checkpoint = resume or Checkpoint(
            {**header, "iterations": []}, {"periods": np.zeros(0)}
        )
        context = self.simulator.get_mutable_context()
        if self.checkpoint.learning_state is not None:
            self.learner.set_learning_state(
                self.learner.GetMyMutableContextFromRoot(context),
                self.checkpoint.learning_state,
            )
        self.writer = (
            RunWriter(
                out,
                scenario_yaml or dump_scenario(settings),
                force=force,
                resume=resume,
            )
            if out is not None
            else None
        )
        self.interrupted_trial: int | None = None

    def _pace(self, until_s: float) -> None:
        """Wait for the wall clock's tick, handling every status as it comes
        (a Drake subscription keeps only the latest message: waiting asleep,
        as the Simulator's own pacing does, drops all but the last to arrive
        in the wait). A tick already late is not waited for."""
        if self.clock.lockstep:
            return
        while time.monotonic() < until_s:
            if not drain(self.lcm):
                time.sleep(PACING_POLL_S)

    def _on_status(self, data: bytes) -> None:
        # the reader thread's (or the memq subscription's) whole share: keep
        # the latest bytes of the right type; decoding and checking them is
        # the loop's, once a tick
        if data[:8] != STATUS_FINGERPRINT:  # not an lcmt_panda_status
            self.mailbox.refused["junk"] += 1
            return
        self._latest_status_bytes = data
        self._statuses_received += 1

    @property
    def status_count(self) -> int:
        """The statuses received so far (valid or not)."""
        return self._statuses_received

    @property
    def last_status_s(self) -> float | None:
        return self.mailbox.last_s

    def _take_status(self, context) -> None:
        """The latest status received, checked, into the diagram; a fault stops."""
        data, self._latest_status_bytes = self._latest_status_bytes, None
        if data is not None:
            self.mailbox.handle(data)
        if self.mailbox.fault is not None:
            raise LcmRobotError(
                f"{self.mailbox.fault}; stopped commanding (the driver's "
                "fallback holds the arm)"
            )
        if self.mailbox.fresh:
            self.status.set_status(
                self.status.GetMyMutableContextFromRoot(context), self.mailbox
            )

    def _watchdog(self, what: str) -> None:
        limit = self.settings.lcm.watchdog_s
        now = self.clock.monotonic()
        if self.last_status_s is None:
            if now - self._waiting_since > self.settings.lcm.wait_s:
                raise LcmRobotError(
                    f"no {self.settings.lcm.status_channel} in "
                    f"{self.settings.lcm.wait_s:g} s (lcm.wait_s): is the robot "
                    "(its driver, or scilc robot-sim) on the same lcm.url?"
                )
            return
        if now - self.last_status_s > limit:
            raise LcmRobotError(
                f"watchdog: no {self.settings.lcm.status_channel} for "
                f"{(now - self.last_status_s) * 1e3:.0f} ms (lcm.watchdog_s "
                f"{limit * 1e3:g} ms) {what}; stopped commanding (the driver's "
                "fallback holds the arm)"
            )

    @property
    def periods(self) -> np.ndarray:
        return np.asarray(self.checkpoint.trajectories["periods"], dtype=float)

    def check_reference(self, context) -> None:
        """The reference about to be played: every checked point reachable and
        inside the joint limits (else the run stops before the trial)."""
        Td = self.settings.periods.desired_period_s
        learner_context = self.learner.GetMyMutableContextFromRoot(context)
        times = np.linspace(0.0, Td, REFERENCE_CHECK_POINTS)
        points = self.learner.signal_at_desired_pace(learner_context, times)
        guess = self.start_positions
        for time_s, point in zip(times, points, strict=True):
            try:
                guess = self.kinematics.solve_positions(point, guess)
            except InputError as error:
                raise LcmRobotError(
                    f"the learned reference leaves the workspace at s = {time_s:.3g} s "
                    f"({' '.join(str(error).split())}); not played"
                ) from None
            violation = joint_limit_violation(self.plant, guess[None, :])
            if violation is not None:
                raise LcmRobotError(
                    f"the learned reference needs {violation.split(' at sample')[0]} "
                    f"at s = {time_s:.3g} s; not played"
                )

    def _plausible_period(self, period_s: float) -> bool:
        """An announced T_i a trial of this task can have (a 'start' with
        another is ignored): finite, in [MIN_PERIOD_S, MAX_PERIOD_FACTOR Td]."""
        desired = self.settings.periods.desired_period_s
        return bool(
            np.isfinite(period_s)
            and MIN_PERIOD_S <= period_s <= MAX_PERIOD_FACTOR * desired
        )

    def _playback_period(self, announced_s: float) -> float:
        knowledge = self.settings.knowledge()
        periods = np.append(self.periods, announced_s)
        playback = knowledge.playback_periods(
            periods, self.settings.periods.desired_period_s
        )
        return announced_s if playback is None else float(playback[-1])

    def steps(self) -> Iterator[None]:
        """The trials, one tick per yield (see :mod:`scilc_drake.hardware`)."""
        context = self.simulator.get_mutable_context()
        learner_context = self.learner.GetMyMutableContextFromRoot(context)
        first = len(self.checkpoint.summary["iterations"]) + 1
        self._waiting_since = self.clock.monotonic()
        for iteration in range(first, self.last_iteration + 1):
            self.check_reference(context)
            self.channel.publish("ready", iteration)
            said_ready = self.clock.monotonic()
            start = None
            while start is None:
                drain(self.lcm)
                self._take_status(context)
                event = self.channel.take(("start",))
                if event is not None and event.iteration == iteration:
                    if self._plausible_period(event.period_s):
                        start = event
                        break
                    self.channel.ignored += 1  # a period no trial of this task has
                self._watchdog(f"while waiting for trial {iteration}")
                if (
                    self.clock.monotonic() - self._waiting_since
                    > self.settings.lcm.wait_s
                ):
                    raise LcmRobotError(
                        f"no 'start' of trial {iteration} on "
                        f"{self.settings.lcm.trial_channel} in "
                        f"{self.settings.lcm.wait_s:g} s (lcm.wait_s)"
                    )
                now = self.clock.monotonic()
                if now - said_ready >= READY_REPEAT_S:  # a robot that came late
                    self.channel.publish("ready", iteration)
                    said_ready = now
                self.clock.sleep_until(now + self.tick_s)
                yield
            yield from self._trial(iteration, start.period_s, context, learner_context)
            self._waiting_since = self.clock.monotonic()
        self.channel.publish("done", self.last_iteration)

    def _trial(self, iteration, announced_s, context, learner_context):
        played_s = self._playback_period(announced_s)
        self.interrupted_trial = iteration
        context.SetTime(0.0)
        self.learner.start_trial(learner_context, announced_s, played_s)
        estimator = self.phase_estimator
        if estimator is not None:  # online: phase 0 at the predicted rate
            estimator.start_trial(
                estimator.GetMyMutableContextFromRoot(context),
                played_s,
                self.learner.learning_state(learner_context).phase_template,
            )
        estimate_context = self.force_estimate.GetMyMutableContextFromRoot(context)
        estimate_context.SetDiscreteState(
            np.zeros(estimate_context.get_discrete_state_vector().size())
        )
        controller = self.learning_controller
        controller.reset_force_filter(controller.GetMyMutableContextFromRoot(context))
        self.command.reset(self.command.GetMyMutableContextFromRoot(context))
        for logger in self.loggers.values():
            logger.FindMutableLog(context).Clear()
        self.stamps.stamps = []
        timing = HardwareTiming()
        status_before = self.status_count
        wall_start = time.monotonic()
        self._take_status(context)
        longest = TRIAL_LENGTH_FACTOR * announced_s
        k = 0
        pause_collector()
        try:
            self.simulator.Initialize()
            while True:
                drain(self.lcm)
                self._take_status(context)
                end = self.channel.take(("end",))
                if end is not None and end.iteration == iteration:
                    break
                if end is not None:  # another trial's 'end': not this one's
                    self.channel.ignored += 1
                where = f"in trial {iteration} at t = {context.get_time():.3f} s"
                self._watchdog(where)
                if context.get_time() > longest:
                    raise LcmRobotError(
                        f"trial {iteration} did not end within {longest:g} s (no "
                        f"'end' on {self.settings.lcm.trial_channel}); stopped "
                        "commanding"
                    )
                k += 1
                try:
                    self.simulator.AdvanceTo(k * self.tick_s)
                except NonFiniteCommandError as error:
                    raise LcmRobotError(
                        f"{error} {where}; stopped commanding"
                    ) from None
                self._pace(wall_start + k * self.tick_s)
                yield
        finally:  # a stop inside the trial leaves the collector on too
            resume_collector(collect=False)
        gc.collect()
        length_s = context.get_time()
        timing.wall_s = time.monotonic() - wall_start
        if self.clock.lockstep:
            timing.wall_s = length_s  # the rounds are the time
        timing.status_received = self.status_count - status_before
        timing.command_stamps = list(self.stamps.stamps)
        self.learner.set_trial_period(learner_context, length_s, played_s)
        self.diagram.ForcedPublish(context)
        signals = {name: read_log(lg, context) for name, lg in self.loggers.items()}
        times = signals["state"][0]
        signals[PLAYED] = (times, self.learner.played_signal(learner_context, times))
        self.learner.ExecuteForcedEvents(
            learner_context, publish=False
        )  # eq. (23)/(27)
        record, arrays = self._measure(iteration, length_s, played_s, signals)
        record.update(
            timing.record(length_s, self.command.saturations, self.clock.lockstep)
        )
        checkpoint = self.checkpoint
        checkpoint.trajectories["periods"] = np.append(self.periods, length_s)
        checkpoint.learning_state = self.learner.learning_state(learner_context)
        checkpoint.summary["iterations"].append(record)
        checkpoint.trajectories.update(arrays)
        if self.writer is not None:
            self.writer.write(checkpoint, iteration, arrays)
        self.interrupted_trial = None

    def _measure(self, iteration, length_s, played_s, signals):
        times, states = signals["state"]
        num_positions = self.plant.num_positions()
        X = end_effector_positions(self.kinematics, states)
        F_h = signals["measured_force"][1]
        X_h = X + F_h @ np.linalg.inv(self.settings.Kh).T  # the human spring, inverted
        record = {"iteration": iteration, "period": float(length_s)}
        record["played_period"] = float(played_s)
        record.update(error_metrics(X - X_h))
        record["max_force"] = float(np.max(np.linalg.norm(F_h, axis=1)))
        arrays = {
            iteration_key("time", iteration): times,
            iteration_key("X", iteration): X,
            iteration_key("X_r", iteration): signals[PLAYED][1],
            iteration_key("X_h", iteration): X_h,
            iteration_key("F_h", iteration): F_h,
            iteration_key("q", iteration): states[:, :num_positions],
        }
        if PHASE in signals:  # the online estimate [sigma, dsigma/dt] as it ran
            arrays[iteration_key(PHASE, iteration)] = signals[PHASE][1]
        return record, arrays

    def finish(self) -> None:
        """Stop the status reader and close the run folder (trajectories.npz)."""
        if self._status_reader is not None:
            self._status_reader.stop()
            self._status_reader = None
        if self.writer is not None:
            self.writer.finish(self.checkpoint)
            self.writer = None
