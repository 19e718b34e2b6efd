"""The trial protocol of ``scilc robot-sim`` and ``scilc hardware`` over LCM.

On ``lcm.trial_channel`` (``lcmt_drake_signal``: val = [event, iteration,
period_s]): the controller says ``ready`` i (its update is done, the
reference checked), the robot ``start`` i (with T_i) and ``end`` i; the
controller ``done`` when it has run its iterations (:class:`TrialChannel`,
:func:`trial_message`, :func:`parse_trial_message`). Also what both sides
share: their clocks (:class:`WallClock` for a process, :class:`LockstepClock`
for both in one), handling the bus (:func:`drain`, :class:`UdpmChannelReader`),
its checks (:func:`check_bus`: a ``udpm://`` URL without a multicast route is
refused before anything runs; :func:`check_lcm_settings`) and the one error
that stops either side (:class:`LcmRobotError`).
"""

from __future__ import annotations

import gc
import math
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass

from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm

from scilc_drake.core.errors import InputError
from scilc_drake.experiments.scenarios import Sim2Settings
from scilc_drake.systems.panda_lcm import wall_clock_us

TRIAL_EVENTS = ("ready", "start", "end", "done")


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
    """The clocks of :func:`~scilc_drake.hardware.lockstep.run_lockstep`: one driver tick per round, from the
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
    """An encoded ``lcmt_drake_signal`` of the trial channel: val = [event's
    code (its index in TRIAL_EVENTS), iteration, period_s], stamped ``utime``."""
    message = lcmt_drake_signal()
    message.dim = 3
    message.val = [float(TRIAL_EVENTS.index(event)), float(iteration), float(period_s)]
    message.coord = ["event", "iteration", "period_s"]
    message.timestamp = int(utime)
    return message.encode()


@dataclass(frozen=True)
class TrialEvent:
    """One message of the trial channel, decoded."""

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


def pause_collector() -> None:
    """No garbage collection during a trial (a full collection stalled the
    1 kHz loop by tens of ms); what a trial leaves is collected after it."""
    gc.disable()


def resume_collector(collect: bool = True) -> None:
    """Garbage collection on again after a trial (and, with ``collect``, now)."""
    gc.enable()
    if collect:
        gc.collect()


def open_lcm(url: str) -> DrakeLcm:
    """The bus at ``url``; a URL LCM refuses is one line (InputError)."""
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


def check_lcm_settings(settings: Sim2Settings, num_joints: int) -> None:
    """What both programs refuse of a scenario before anything runs: torque
    limits of another joint count, oracle-phase knowledge, disturbances."""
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
