"""The learning loop over LCM, the Drake way (issue 23): ``scilc robot-sim``
is the robot, ``scilc hardware`` the controller, as drake-franka-driver and a
Drake controller are on a lab's Panda.

**robot-sim** (:class:`RobotSim`): the scenario's arm (a MultibodyPlant from its
URDF), its simulated human pushing on the held point, and the driver's rules
(:class:`~scilc_drake.systems.panda_lcm.SimulatedPandaDriver`): it publishes
``lcmt_panda_status`` at ``lcm.rate_hz`` stamped with the wall clock, the
external-torque estimate in the driver's sign with a noise model, and takes
``lcmt_panda_command`` in torque mode (mode and size checked, gravity added by
"the robot", an expired command replaced by the damping fallback; every
verdict counted). It announces the human's trials on ``lcm.trial_channel``, as
a lab's trigger (a button, a foot pedal) would.

**hardware** (:class:`HardwareController`): status in, the human's force from
tau_ext (F_h = -(J^T)^+ tau_ext, low-passed), Simulation II's impedance
controller and learner, torques out without gravity, rate- and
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
refused before anything runs (:func:`check_bus`: LCM would lose every
message between the processes silently).

Both sides are generators (:meth:`RobotSim.steps`, :meth:`HardwareController.steps`)
that yield after every driver tick: a process runs one to its end in real time
(Drake's Simulator paced at rate 1, idle ticks paced by sleep), and
:func:`run_lockstep` runs both in one process over ``memq://``, alternating
tick by tick on a :class:`LockstepClock`: deterministic, as fast as the
machine, the same code.

What this does not guarantee: soft real time only (Python and Drake's
Simulator pacing, not a hard real-time loop; on a lab's Panda the driver keeps
the 1 kHz loop and its own safety), and the force is libfranka's estimate,
not a sensor's.
"""

from __future__ import annotations

import copy
import gc
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from drake import lcmt_drake_signal, lcmt_panda_command, lcmt_panda_status
from pydrake.lcm import DrakeLcm
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.lcm import (
    LcmInterfaceSystem,
    LcmPublisherSystem,
    LcmSubscriberSystem,
)
from pydrake.systems.primitives import (
    ConstantVectorSource,
    LinearSystem,
    Multiplexer,
)
from scipy.linalg import expm

from scilc_drake.core.errors import InputError
from scilc_drake.core.ilc import Variation
from scilc_drake.core.results import error_metrics, iteration_key
from scilc_drake.experiments.checks import MIN_PERIOD_S
from scilc_drake.experiments.experiment import (
    PHASE,
    PLAYED,
    Checkpoint,
    RunWriter,
    add_loggers,
    apply_simulator_config,
    connect_phase_signal,
    make_learner,
    read_log,
)
from scilc_drake.experiments.scenarios import Sim2Settings, dump_scenario
from scilc_drake.experiments.sim2 import (
    add_arm,
    check_reachable,
    end_effector_positions,
    joint_limit_violation,
    make_controller,
)
from scilc_drake.systems.arm import ArmKinematics
from scilc_drake.systems.human import HumanPartner
from scilc_drake.systems.panda_lcm import (
    ExternalForceEstimate,
    NonFiniteCommandError,
    PandaStatusSource,
    SafePandaCommand,
    SimulatedPandaDriver,
    SimulatedPandaStatus,
    StatusMailbox,
    TorqueCommand,
    WallClockPandaCommandSender,
    status_message,
    wall_clock_us,
)
from scilc_drake.systems.phase_estimator import HumanTargetEstimate

TRIAL_EVENTS = ("ready", "start", "end", "done")
# the first 8 bytes of every encoded lcmt_panda_status
STATUS_FINGERPRINT = lcmt_panda_status._get_packed_fingerprint()
# the learned reference is checked at this many points before it is played
REFERENCE_CHECK_POINTS = 41
# the controller's poll of the bus while it waits for its next tick (s)
PACING_POLL_S = 1e-4
# an announced period above this many times Td is not one of the task's
MAX_PERIOD_FACTOR = 3.0
# a trial that has not ended after this many times its announced period stops
TRIAL_LENGTH_FACTOR = 3.0


class LcmRobotError(RuntimeError):
    """One process of the pair cannot go on (one line why; the run folder
    holds every iteration before)."""


# ---- clocks ---------------------------------------------------------------------
class WallClock:
    """The real clocks: wall time for stamps (us since the epoch), a monotonic
    one for waits and the watchdog, and pacing by sleep."""

    lockstep = False

    def us(self) -> int:
        return wall_clock_us()

    def monotonic(self) -> float:
        return time.monotonic()

    def sleep_until(self, monotonic_s: float) -> None:
        delay = monotonic_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)


class LockstepClock:
    """The clocks of :func:`run_lockstep`: one driver tick per round, from the
    wall clock's epoch time at the start (a stamp from the simulation's time
    is as old here as on a real driver)."""

    lockstep = True

    def __init__(self, tick_s: float):
        self._start_us = wall_clock_us()
        self._tick_us = round(tick_s * 1e6)
        self.ticks = 0

    def advance(self) -> None:
        self.ticks += 1

    def us(self) -> int:
        return self._start_us + self.ticks * self._tick_us

    def monotonic(self) -> float:
        return self.ticks * self._tick_us * 1e-6

    def sleep_until(self, monotonic_s: float) -> None:
        pass  # the rounds are the time


# ---- the trial channel ------------------------------------------------------------
def trial_message(event: str, iteration: int, period_s: float, utime: int) -> bytes:
    message = lcmt_drake_signal()
    message.dim = 3
    message.val = [float(TRIAL_EVENTS.index(event)), float(iteration), float(period_s)]
    message.coord = ["event", "iteration", "period_s"]
    message.timestamp = int(utime)
    return message.encode()


@dataclass(frozen=True)
class TrialEvent:
    event: str
    iteration: int
    period_s: float


def parse_trial_message(data: bytes) -> TrialEvent | None:
    """The event, or None for a message that is not one (ignored, counted)."""
    try:
        message = lcmt_drake_signal.decode(data)
    except Exception:  # another type on the channel, a torn datagram
        return None
    values = list(message.val)
    if message.dim != 3 or len(values) != 3 or not all(map(math.isfinite, values)):
        return None
    code, iteration, period_s = values
    if code not in range(len(TRIAL_EVENTS)) or iteration != int(iteration):
        return None
    return TrialEvent(TRIAL_EVENTS[int(code)], int(iteration), float(period_s))


class TrialChannel:
    """The trial protocol's messages on the bus: what arrived, in order."""

    def __init__(self, lcm: DrakeLcm, channel: str, clock):
        self._lcm, self._channel, self._clock = lcm, channel, clock
        self.received: deque[TrialEvent] = deque(maxlen=1000)
        self.ignored = 0
        lcm.Subscribe(channel, self._handle)

    def _handle(self, data: bytes) -> None:
        event = parse_trial_message(data)
        if event is None:
            self.ignored += 1
        else:
            self.received.append(event)

    def publish(self, event: str, iteration: int, period_s: float = 0.0) -> None:
        self._lcm.Publish(
            self._channel, trial_message(event, iteration, period_s, self._clock.us())
        )

    def take(self, events: tuple[str, ...]) -> TrialEvent | None:
        """The first received event of one of ``events`` (dropping those before
        it that are not), or None."""
        while self.received:
            event = self.received.popleft()
            if event.event in events:
                return event
        return None


# the most messages one drain handles (a backlog of a stalled second at most)
MAX_DRAINED = 5000


def drain(lcm: DrakeLcm) -> int:
    """Handle every pending message: one HandleSubscriptions(0) handles one
    (measured, pydrake 1.51.1: at one call per 5 ms, 80 % of a 1 kHz stream
    was lost), so a loop that calls it once per tick falls behind two
    channels at 1 kHz."""
    handled = 0
    while handled < MAX_DRAINED and lcm.HandleSubscriptions(0) > 0:
        handled += 1
    return handled


def _pause_collector() -> None:
    """No garbage collection during a trial (a full collection stalled the
    1 kHz loop by tens of ms); what a trial leaves is collected after it."""
    gc.disable()


def _resume_collector(collect: bool = True) -> None:
    gc.enable()
    if collect:
        gc.collect()


def open_lcm(url: str) -> DrakeLcm:
    try:
        return DrakeLcm(url)
    except Exception as error:
        raise InputError(f"lcm.url {url!r}: {' '.join(str(error).split())}") from None


def check_bus(url: str) -> None:
    """Refuse a ``udpm://`` URL whose multicast group has no route: LCM then
    still delivers a process's messages to itself, but no other process
    receives any, and Publish raises nothing (it prints a warning). A UDP
    socket's connect() is the kernel's route lookup, and it fails at once."""
    if not url.startswith("udpm://"):
        return  # memq:// is in-process
    address = url.removeprefix("udpm://").split("?")[0]
    group, _, port = address.partition(":")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
            probe.connect((group, int(port or 7667)))
    except (OSError, ValueError) as error:
        raise InputError(
            f"LCM at {url}: no route to the multicast group {group} ({error}); "
            "the other process would receive nothing. Add one: ip route add "
            "224.0.0.0/4 dev lo (one machine) or dev <the robot's interface>"
        ) from None


# a trial logs at most this many samples (the learner's and the loggers')
MAX_SAMPLES_PER_TRIAL = 2_000_000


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


def _check_lcm_settings(settings: Sim2Settings, num_joints: int) -> None:
    if len(settings.lcm.torque_limits_nm) != num_joints:
        raise InputError(
            f"lcm.torque_limits_nm lists {len(settings.lcm.torque_limits_nm)} "
            f"limits for an arm of {num_joints} joints"
        )
    knowledge = settings.knowledge()
    if knowledge.knows_phase:
        raise InputError(
            "scilc hardware and robot-sim take period_knowledge 'oracle', "
            "'predicted' or 'online', not 'oracle-phase' (no robot is told the "
            "human's phase map before a trial)"
        )
    if settings.disturbance_blocks():
        raise InputError(
            "scilc hardware and robot-sim take no disturbances blocks (the force "
            "is estimated from tau_ext, with lcm.external_torque_noise_nm)"
        )


class UdpmChannelReader:
    """Every message of one channel of a ``udpm://`` bus, read from a socket
    of its own by a thread (``socket.recv`` waits without the GIL): LCM's
    short-message datagrams ("LC02", a sequence number, the channel, the
    payload; LCM fragments only messages over 64 kB), each handed to
    ``handler(payload)``. Sockets share the port as LCM's do (SO_REUSEADDR,
    SO_REUSEPORT)."""

    MAGIC = 0x4C433032

    def __init__(self, url: str, channel: str, handler):
        address = url.removeprefix("udpm://").split("?")[0]
        group, _, port = address.rpartition(":")
        self._channel = channel.encode()
        self._handler = handler
        self.datagrams = 0
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if hasattr(socket, "SO_REUSEPORT"):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 21)
        sock.bind(("", int(port)))
        membership = socket.inet_aton(group) + socket.inet_aton("0.0.0.0")
        sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
        sock.settimeout(0.1)
        self._socket = sock
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self._socket.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            if len(data) < 9 or int.from_bytes(data[:4], "big") != self.MAGIC:
                continue  # a fragment of a large message, or not LCM's
            end = data.find(b"\0", 8)
            if end < 0 or data[8:end] != self._channel:
                continue
            self.datagrams += 1
            self._handler(data[end + 1 :])

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()
        self._socket.close()


# ---- the robot --------------------------------------------------------------------
@dataclass
class RobotTrialReport:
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
        clock: :class:`WallClock` (a process) or :class:`LockstepClock`.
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
        _check_lcm_settings(settings, plant.num_velocities())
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

    def steps(self):
        """The trials, one tick per yield (see the module docstring)."""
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
            _pause_collector()
            self.simulator.Initialize()
            ticks = round(period_s / self.tick_s)
            for k in range(1, ticks + 1):
                drain(self.lcm)  # the commands: one per tick, and the trial channel
                self.simulator.AdvanceTo(min(k * self.tick_s, period_s))
                yield
            if context.get_time() < period_s:
                self.simulator.AdvanceTo(period_s)
            self.diagram.ForcedPublish(context)
            _resume_collector(collect=False)  # its idle thread publishes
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


# ---- the controller --------------------------------------------------------------
def discrete_force_filter(settings: Sim2Settings, period_s: float) -> LinearSystem:
    """Eq. (12), Kv dF'/dt + Kp F' = F_h, held over each period (ZOH)."""
    n = settings.task_space.dimension
    Kv_inverse = np.linalg.inv(settings.Kv)
    A, B = -Kv_inverse @ settings.Kp, Kv_inverse
    block = np.zeros((2 * n, 2 * n))
    block[:n, :n], block[:n, n:] = A * period_s, B * period_s
    exponential = expm(block)
    return LinearSystem(
        exponential[:n, :n],
        exponential[:n, n:],
        np.eye(n),
        np.zeros((n, n)),
        period_s,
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
    """Simulation II's controller and learner against a Panda over LCM (see the
    module docstring).

    Args:
        settings: the scenario (its gains, learning and ``lcm`` block).
        lcm: the bus.
        clock: :class:`WallClock` (a process) or :class:`LockstepClock`.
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
        _check_lcm_settings(settings, num_joints)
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
        ilc = settings.make_ilc()
        initial_reference = settings.task.first_reference.position(ilc.grid.points)
        self.learner = builder.AddNamedSystem(
            "learner",
            make_learner(
                settings,
                ilc,
                initial_reference,
                phase_signal_size=settings.task_space.dimension,
            ),
        )
        self.controller = builder.AddNamedSystem(
            "controller", make_controller(settings, self.robot, kinematics)
        )
        self.force_filter = builder.AddNamedSystem(
            "force_filter", discrete_force_filter(settings, tick)
        )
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
        connect(
            state.get_output_port(), self.controller.GetInputPort("estimated_state")
        )
        connect(
            self.learner.GetOutputPort("signal_with_derivatives"),
            self.controller.GetInputPort("reference"),
        )
        connect(
            force_estimate.GetOutputPort("force"),
            self.controller.GetInputPort("interaction_force"),
        )
        connect(
            force_estimate.GetOutputPort("force_rate"),
            self.controller.GetInputPort("interaction_force_rate"),
        )
        connect(
            force_estimate.GetOutputPort("force"), self.force_filter.get_input_port()
        )
        connect(
            self.force_filter.get_output_port(),
            self.learner.GetInputPort("learning_signal"),
        )
        connect(
            self.controller.GetOutputPort("generalized_force"),
            self.command.GetInputPort("generalized_force"),
        )
        connect(positions, self.command.GetInputPort("position_measured"))
        connect(self.command.get_output_port(), sender.get_input_port())
        connect(sender.get_output_port(), self.command_out.get_input_port())
        self.phase_estimator = None
        if settings.uses_phase_signal:  # method phase, online: the human's target
            target = builder.AddNamedSystem(
                "human_target_estimate", HumanTargetEstimate(kinematics, settings.Kh)
            )
            connect(state.get_output_port(), target.GetInputPort("estimated_state"))
            connect(
                force_estimate.GetOutputPort("force"),
                target.GetInputPort("interaction_force"),
            )
            self.phase_estimator = connect_phase_signal(
                settings, builder, self.learner, target.GetOutputPort("human_target")
            )
        self.loggers = add_loggers(
            settings,
            builder,
            {
                "state": state.get_output_port(),
                "measured_force": force_estimate.GetOutputPort("force"),
                **(
                    {}
                    if self.phase_estimator is None
                    else {PHASE: self.phase_estimator.GetOutputPort("phase")}
                ),
            },
        )
        self.force_estimate = force_estimate
        self.diagram = builder.Build()
        self.simulator = Simulator(self.diagram)
        self.start_positions = check_reachable(settings, kinematics)
        self.controller.set_nominal_posture(
            self.controller.GetMyMutableContextFromRoot(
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

    def steps(self):
        """The trials, one tick per yield (see the module docstring)."""
        context = self.simulator.get_mutable_context()
        learner_context = self.learner.GetMyMutableContextFromRoot(context)
        first = len(self.checkpoint.summary["iterations"]) + 1
        self._waiting_since = self.clock.monotonic()
        for iteration in range(first, self.last_iteration + 1):
            self.check_reference(context)
            self.channel.publish("ready", iteration)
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
        for system in (self.force_estimate, self.force_filter):
            system.GetMyMutableContextFromRoot(context).SetDiscreteState(
                np.zeros(
                    system.GetMyContextFromRoot(context)
                    .get_discrete_state_vector()
                    .size()
                )
            )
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
        _pause_collector()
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
            _resume_collector(collect=False)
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
        if self._status_reader is not None:
            self._status_reader.stop()
            self._status_reader = None
        if self.writer is not None:
            self.writer.finish(self.checkpoint)
            self.writer = None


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
