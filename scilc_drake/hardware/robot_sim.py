"""``scilc robot-sim``: the simulated Panda and its human over LCM.

The scenario's arm (a MultibodyPlant from its URDF), its simulated human
pushing on the held point, and the driver's rules
(:class:`~scilc_drake.systems.panda_lcm_robot.SimulatedPandaDriver`): it publishes
``lcmt_panda_status`` at ``lcm.rate_hz`` stamped with the wall clock, the
external-torque estimate in the driver's sign with a noise model, and takes
``lcmt_panda_command`` in torque mode (mode and size checked, gravity added by
"the robot", an expired command replaced by the damping fallback; every
verdict counted). It announces the human's trials on ``lcm.trial_channel``
(:mod:`scilc_drake.hardware.protocol`), as a lab's trigger (a button, a foot
pedal) would.
"""

from __future__ import annotations

import copy
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from drake import lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import (
    LcmInterfaceSystem,
    LcmPublisherSystem,
    LcmSubscriberSystem,
)
from pydrake.systems.primitives import ConstantVectorSource

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import Variation
from scilc_drake.core.results import error_metrics
from scilc_drake.experiments.builders import add_loggers, apply_simulator_config
from scilc_drake.experiments.experiment import read_log
from scilc_drake.experiments.scenarios import Sim2Settings
from scilc_drake.experiments.sim2 import (
    add_arm,
    check_reachable,
    end_effector_positions,
)
from scilc_drake.hardware.protocol import (
    LcmRobotError,
    TrialChannel,
    TrialEvent,
    check_lcm_settings,
    drain,
    pause_collector,
    resume_collector,
)
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.panda_lcm import SafePandaCommand
from scilc_drake.systems.panda_lcm_robot import (
    SimulatedPandaDriver,
    SimulatedPandaStatus,
    status_message,
)


def _check_fallback_damping(settings: Sim2Settings, plant, start_positions) -> None:
    """The fallback's damping held over a tick, v_{k+1} = (1 - d h M^-1) v_k,
    stays stable only for d h lambda_max(M^-1) < 2; refused from 1 (it
    would ring, then blow up on the light distal links)."""
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, start_positions)
    inverse = np.linalg.inv(plant.CalcMassMatrix(context))
    step = settings.lcm.fallback_damping / settings.lcm.rate_hz
    factor = step * float(np.max(np.linalg.eigvalsh(0.5 * (inverse + inverse.T))))
    if factor >= 1.0:
        raise InputError(
            f"lcm.fallback_damping {settings.lcm.fallback_damping:g} N m s/rad held "
            f"over a tick of lcm.rate_hz {settings.lcm.rate_hz:g} Hz is unstable on "
            f"this arm (d h lambda_max(M^-1) = {factor:.3g}, needs < 1): lower it "
            f"below {settings.lcm.fallback_damping / factor:.3g} or raise the rate"
        )


@dataclass
class RobotTrialReport:
    """What robot-sim measured of one trial (the truth the controller cannot
    see) and the driver's verdicts on its commands."""

    iteration: int
    period: float
    max_error: float
    rms_error: float
    max_force: float
    commands: dict
    status_published: int
    realtime_rate: float | None = None  # None in lockstep (the rounds are the time)

    def as_dict(self) -> dict:
        ticks = sum(self.commands.values())
        return {
            "iteration": self.iteration,
            "period": self.period,
            "max_error": self.max_error,
            "rms_error": self.rms_error,
            "max_force": self.max_force,
            "commands": dict(self.commands),
            "expired_share": self.commands["expired"] / ticks if ticks else 0.0,
            "status_published": self.status_published,
            "realtime_rate": self.realtime_rate,
        }


class RobotSim:
    """The simulated Panda and its human (see the module docstring).

    Args:
        settings: the scenario (its arm, human, periods and ``lcm`` block).
        lcm: the bus.
        clock: :class:`~scilc_drake.hardware.protocol.WallClock` (a process) or
            :class:`~scilc_drake.hardware.protocol.LockstepClock`.
        iterations: trials to run at most (default: the scenario's).
    """

    def __init__(self, settings: Sim2Settings, lcm: DrakeLcm, clock, iterations=None):
        settings.validate()
        self.settings, self.lcm, self.clock = settings, lcm, clock
        spec = settings.lcm
        self.tick_s = 1.0 / spec.rate_hz
        self.periods = settings.trial_periods()[: iterations or settings.iterations]
        builder = DiagramBuilder()
        plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
        self.robot, kinematics = add_arm(settings, plant)
        check_lcm_settings(settings, plant.num_velocities())
        self.plant, self.kinematics = plant, kinematics
        Td = settings.periods.desired_period_s
        self.human = builder.AddNamedSystem(
            "human",
            HumanPartner(
                plant,
                self.robot.end_effector,
                settings.Kh,
                settings.human.path,
                Td,
                Variation.parse(settings.periods.variation),
                kinematics,
                settings.periods.warp_harmonics,
            ),
        )
        self.period_source = builder.AddNamedSystem(
            "trial_period", ConstantVectorSource([Td])
        )
        self.driver = builder.AddNamedSystem(
            "driver",
            SimulatedPandaDriver(
                plant,
                spec.fallback_damping,
                self.tick_s,
                spec.expire_s,
                clock.us,
                spec.torque_limits_nm,
            ),
        )
        status_kinematics = ArmKinematics(
            plant,
            self.robot.end_effector,
            settings.task_space,
            self.robot.end_effector_offset_m,
        )
        self.status = builder.AddNamedSystem(
            "status",
            SimulatedPandaStatus(
                status_kinematics, spec.external_torque_noise_nm, self.tick_s, clock.us
            ),
        )
        builder.AddNamedSystem("lcm", LcmInterfaceSystem(lcm))
        command_in = builder.AddNamedSystem(
            "command_subscriber",
            LcmSubscriberSystem.Make(
                spec.command_channel, SafePandaCommand, lcm, use_cpp_serializer=False
            ),
        )
        self.status_out = builder.AddNamedSystem(
            "status_publisher",
            LcmPublisherSystem.Make(
                spec.status_channel,
                lcmt_panda_status,
                lcm,
                publish_period=self.tick_s,
                use_cpp_serializer=False,
            ),
        )
        state = plant.get_state_output_port()
        connect = builder.Connect
        connect(state, self.human.GetInputPort("estimated_state"))
        connect(
            self.period_source.get_output_port(),
            self.human.GetInputPort("trial_period"),
        )
        connect(
            self.human.GetOutputPort("applied_spatial_force"),
            plant.get_applied_spatial_force_input_port(),
        )
        connect(
            command_in.get_output_port(), self.driver.GetInputPort("lcmt_panda_command")
        )
        connect(state, self.driver.GetInputPort("estimated_state"))
        connect(
            self.driver.GetOutputPort("generalized_force"),
            plant.get_applied_generalized_force_input_port(),
        )
        connect(state, self.status.GetInputPort("estimated_state"))
        connect(
            self.driver.GetOutputPort("commanded_torque"),
            self.status.GetInputPort("commanded_torque"),
        )
        connect(
            self.human.GetOutputPort("interaction_force"),
            self.status.GetInputPort("interaction_force"),
        )
        connect(self.status.get_output_port(), self.status_out.get_input_port())
        self.loggers = add_loggers(settings, builder, {"state": state})
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        config = copy.copy(settings.simulator)
        # one step per driver tick, of the scenario's scheme (RK3): the torque
        # is held over the tick, and error control cut each tick into ~2.5
        # steps (measured) where real time has room for one
        config.max_step_size = self.tick_s
        config.use_error_control = False
        # the trial's pace: real time for a process (re-applied after every
        # integrator Reset, as the rest of the configuration)
        config.target_realtime_rate = 0.0 if clock.lockstep else 1.0
        apply_simulator_config(config, self.simulator)
        self._config = config
        self.start_positions = check_reachable(settings, kinematics)
        _check_fallback_damping(settings, plant, self.start_positions)
        self._idle_template = None
        self._idle_status()
        self.channel = TrialChannel(lcm, spec.trial_channel, clock)
        self.reports: list[RobotTrialReport] = []
        self.idle_commands = 0  # commands that arrived between trials
        lcm.Subscribe(spec.command_channel, self._count_idle_command)
        self._in_trial = False
        self._idle = threading.Event()  # set: the idle thread publishes
        self._idle.set()
        self.done_by_controller = False

    def _count_idle_command(self, data: bytes) -> None:
        if not self._in_trial:
            self.idle_commands += 1

    def _idle_status(self) -> lcmt_panda_status:
        """The arm at rest at A between trials (held, no external torque)."""
        if self._idle_template is None:  # once: the thread never touches a plant
            n = self.plant.num_velocities()
            zeros = np.zeros(n)
            scratch = self.plant.CreateDefaultContext()
            self.plant.SetPositions(scratch, self.start_positions)
            gravity = self.plant.CalcGravityGeneralizedForces(scratch)
            self._idle_template = status_message(
                0, self.start_positions, zeros, zeros, -gravity, zeros
            )
        message = copy.copy(self._idle_template)
        message.utime = message.robot_utime = self.clock.us()
        return message

    def _idle_ticks(self, wanted, seconds: float | None, what: str):
        """Idle at the start posture (status published each tick, the bus
        handled) until ``wanted()`` is true or ``seconds`` have passed."""
        start = self.clock.monotonic()
        channel = self.settings.lcm.status_channel
        while True:
            if wanted():
                return
            now = self.clock.monotonic()
            if seconds is not None and now - start >= seconds:
                return
            if seconds is None and now - start > self.settings.lcm.wait_s:
                raise LcmRobotError(
                    f"robot-sim waited {self.settings.lcm.wait_s:g} s for {what} "
                    "(lcm.wait_s): is scilc hardware running on the same lcm.url?"
                )
            if self.clock.lockstep:  # a process publishes from its idle thread
                self.lcm.Publish(channel, self._idle_status().encode())
            drain(self.lcm)
            self.clock.sleep_until(now + self.tick_s)
            yield

    def _publish_idle_status(self, stop: threading.Event) -> None:
        """A process's status between trials, every tick, from a thread: the
        driver never stops publishing, not while robot-sim measures a trial."""
        channel = self.settings.lcm.status_channel
        next_s = time.monotonic()
        while not stop.is_set():
            if not self._idle.is_set():  # a trial: wait for its end, asleep
                self._idle.wait()  # (not polling: that takes the GIL each tick)
                next_s = time.monotonic()
            self.lcm.Publish(channel, self._idle_status().encode())
            next_s += self.tick_s
            stop.wait(max(0.0, next_s - time.monotonic()))

    def steps(self) -> Iterator[None]:
        """The trials, one tick per yield (see :mod:`scilc_drake.hardware`)."""
        if self.clock.lockstep:
            yield from self._trials()
            return
        stop = threading.Event()
        publisher = threading.Thread(
            target=self._publish_idle_status, args=(stop,), daemon=True
        )
        publisher.start()
        try:
            yield from self._trials()
        finally:
            stop.set()
            self._idle.set()
            publisher.join()

    def _trials(self):
        context = self.simulator.get_mutable_context()
        plant_context = self.plant.GetMyMutableContextFromRoot(context)
        settings = self.settings
        done = 0
        while done < len(self.periods):
            ready: list[TrialEvent] = []

            def ready_or_done(ready=ready, done=done):
                # the trial the controller is ready for (a resumed run's next);
                # never one this robot has run or has no period for
                event = self.channel.take(("ready", "done"))
                if event is not None and (
                    (event.event == "done" and event.iteration >= max(done, 1))
                    or done < event.iteration <= len(self.periods)
                ):
                    ready.append(event)
                return bool(ready)

            yield from self._idle_ticks(
                ready_or_done, None, f"the controller's 'ready' (trial > {done})"
            )
            if ready[0].event == "done":
                self.done_by_controller = True
                return
            iteration = done = ready[0].iteration
            period_s = float(self.periods[iteration - 1])
            yield from self._idle_ticks(lambda: False, settings.lcm.rest_s, "")
            # the trial: the arm at A (the human brought it back), time 0
            context.SetTime(0.0)
            self.plant.SetPositions(plant_context, self.start_positions)
            self.plant.SetVelocities(
                plant_context, np.zeros(self.plant.num_velocities())
            )
            self.period_source.get_mutable_source_value(
                self.period_source.GetMyMutableContextFromRoot(context)
            ).SetFromVector([period_s])
            warp = settings.trial_warp(iteration, period_s)
            if warp is not None:
                self.human.set_warp(
                    self.human.GetMyMutableContextFromRoot(context), warp.coefficients
                )
            self.status.start_trial(
                self.status.GetMyMutableContextFromRoot(context),
                settings.seed,
                iteration,
            )
            driver_context = self.driver.GetMyMutableContextFromRoot(context)
            driver_context.get_mutable_discrete_state(0).SetFromVector(
                np.zeros(2 * self.plant.num_velocities())
            )
            self.driver.reset_counts()
            for logger in self.loggers.values():
                logger.FindMutableLog(context).Clear()
            self.simulator.get_mutable_integrator().Reset()
            apply_simulator_config(self._config, self.simulator)  # Reset clears it
            self._in_trial = True
            self._idle.clear()
            self.channel.publish("start", iteration, period_s)
            wall_start = time.monotonic()
            pause_collector()
            self.simulator.Initialize()
            ticks = round(period_s / self.tick_s)
            for k in range(1, ticks + 1):
                drain(self.lcm)  # the commands: one per tick, and the trial channel
                self.simulator.AdvanceTo(min(k * self.tick_s, period_s))
                yield
            if context.get_time() < period_s:
                self.simulator.AdvanceTo(period_s)
            self.diagram.ForcedPublish(context)
            resume_collector(collect=False)  # its idle thread publishes
            self._in_trial = False
            self._idle.set()
            wall_s = time.monotonic() - wall_start
            self.channel.publish("end", iteration, period_s)
            report = self._measure(iteration, period_s, context, ticks)
            if not self.clock.lockstep:
                report.realtime_rate = period_s / wall_s
            self.reports.append(report)
        # the controller may still say 'ready' for a trial that will not come
        yield from self._idle_ticks(lambda: False, settings.lcm.rest_s, "")

    def _measure(self, iteration, period_s, context, ticks) -> RobotTrialReport:
        """The truth the controller cannot see: X - X_h and the human's force."""
        times, states = read_log(self.loggers["state"], context)
        X = end_effector_positions(self.kinematics, states)
        warp = self.settings.trial_warp(iteration, period_s)
        X_h, _ = self.human.desired_at(times, period_s, warp)
        F_h = self.human.interaction_force_at(times, period_s, X, warp)
        metrics = error_metrics(X - X_h)
        return RobotTrialReport(
            iteration,
            float(period_s),
            metrics["max_error"],
            metrics["rms_error"],
            float(np.max(np.linalg.norm(F_h, axis=1))),
            dict(self.driver.counts),
            ticks,
        )

    def report(self) -> dict:
        """The trials' reports and the command totals (robot-sim's --report)."""
        trials = [r.as_dict() for r in self.reports]
        totals = dict.fromkeys(self.driver.counts, 0)
        for trial in trials:
            for name, count in trial["commands"].items():
                totals[name] += count
        ticks = sum(totals.values())
        return {
            "url": self.settings.lcm.url,
            "rate_hz": self.settings.lcm.rate_hz,
            "expire_s": self.settings.lcm.expire_s,
            "trials": trials,
            "commands": totals,
            "expired_share": totals["expired"] / ticks if ticks else 0.0,
            "commands_between_trials": self.idle_commands,
            "ended_by_controller": self.done_by_controller,
        }
