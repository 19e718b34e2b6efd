"""The trial protocol of scilc robot-sim and scilc hardware (hardware.protocol):
its messages on the trial channel, the clocks both sides share, handling the
bus and its checks."""

import gc
import math
import socket
import time

import pytest
from drake import lcmt_drake_signal
from pydrake.lcm import DrakeLcm

from scilc_drake.core.errors import InputError
from scilc_drake.hardware import protocol
from scilc_drake.hardware.protocol import (
    LockstepClock,
    TrialChannel,
    TrialEvent,
    UdpmChannelReader,
    WallClock,
    check_bus,
    check_lcm_settings,
    drain,
    open_lcm,
    parse_trial_message,
    pause_collector,
    resume_collector,
    trial_message,
)
from tests.helpers import exactly, short_scenario


def signal(values) -> bytes:
    """An lcmt_drake_signal of ``values``."""
    message = lcmt_drake_signal()
    message.dim = len(values)
    message.val = [float(v) for v in values]
    message.coord = [str(k) for k in range(len(values))]
    return message.encode()


def test_trial_messages_round_trip_and_junk_is_ignored():
    event = parse_trial_message(trial_message("start", 7, 9.5, 123))
    assert (event.event, event.iteration, event.period_s) == ("start", 7, 9.5)
    assert parse_trial_message(b"\x00" * 5) is None
    junk = lcmt_drake_signal()
    junk.dim = 3
    junk.val = [42.0, 1.0, 1.0]  # no such event
    junk.coord = ["a", "b", "c"]
    assert parse_trial_message(junk.encode()) is None


def test_a_trial_message_is_a_drake_signal_of_event_code_iteration_period():
    message = lcmt_drake_signal.decode(trial_message("end", 12, 1.25, 987654321))
    assert message.dim == 3
    assert list(message.val) == [2.0, 12.0, 1.25]  # "end" is the third event
    assert list(message.coord) == ["event", "iteration", "period_s"]
    assert message.timestamp == 987654321


@pytest.mark.parametrize(
    "code, event", [(0, "ready"), (1, "start"), (2, "end"), (3, "done")]
)
def test_every_event_code_is_read_as_its_event(code, event):
    parsed = parse_trial_message(signal([code, 3, 0.5]))
    assert parsed == TrialEvent(event, 3, 0.5)
    assert type(parsed.iteration) is int and type(parsed.period_s) is float


@pytest.mark.parametrize(
    "values",
    [
        [1, 3],  # two values
        [1, 3, 0.5, 0.0],  # four values
        [1, 3, math.nan],  # a non-finite period
        [1, math.inf, 0.5],  # a non-finite iteration
        [math.nan, 3, 0.5],
        [4, 3, 0.5],  # one past the last event
        [-1, 3, 0.5],  # before the first
        [1.5, 3, 0.5],  # between two events
        [1, 3.5, 0.5],  # not an iteration
    ],
)
def test_a_signal_that_is_not_a_trial_event_is_none(values):
    assert parse_trial_message(signal(values)) is None


def test_the_trial_channel_keeps_what_arrives_and_takes_in_order():
    lcm = DrakeLcm("memq://")
    clock = LockstepClock(1e-3)
    clock.advance()
    heard = []
    lcm.Subscribe("TRIAL", heard.append)
    channel = TrialChannel(lcm, "TRIAL", clock)
    channel.publish("ready", 1)
    channel.publish("start", 1, 2.5)
    lcm.Publish("TRIAL", b"junk")
    channel.publish("end", 1, 2.5)
    lcm.Publish("TRIAL", b"junk")
    channel.publish("done", 1)
    drain(lcm)
    assert channel.ignored == 2
    stamps = [lcmt_drake_signal.decode(d).timestamp for d in heard if d != b"junk"]
    assert stamps == [clock.us()] * 4  # each stamped with the channel's clock
    assert list(channel.received) == [
        TrialEvent("ready", 1, 0.0),  # period 0 by default
        TrialEvent("start", 1, 2.5),
        TrialEvent("end", 1, 2.5),
        TrialEvent("done", 1, 0.0),
    ]
    # 'end' drops the events before it that are not one
    assert channel.take(("end",)) == TrialEvent("end", 1, 2.5)
    assert channel.take(("start",)) is None  # 'done' was dropped looking
    assert not channel.received


def test_the_trial_channel_keeps_the_last_thousand_events():
    lcm = DrakeLcm("memq://")
    channel = TrialChannel(lcm, "TRIAL", LockstepClock(1e-3))
    for iteration in range(1, 1002):
        channel.publish("ready", iteration)
    drain(lcm)
    assert len(channel.received) == 1000
    assert channel.received[0].iteration == 2  # the first was dropped


class _OneByOneBus:
    """A bus whose HandleSubscriptions(0) handles one pending message, as
    udpm:// LCM's does."""

    def __init__(self, pending: int):
        self.pending = pending

    def HandleSubscriptions(self, timeout_millis: int) -> int:
        assert timeout_millis == 0  # never waits
        if not self.pending:
            return 0
        self.pending -= 1
        return 1


def test_drain_handles_every_pending_message_up_to_five_thousand():
    bus = _OneByOneBus(5002)
    assert drain(bus) == 5000
    assert drain(bus) == 2
    assert drain(bus) == 0
    lcm = DrakeLcm("memq://")  # memq:// handles every pending one at once
    got = []
    lcm.Subscribe("A", got.append)
    for k in range(10):
        lcm.Publish("A", bytes([k]))
    assert drain(lcm) == 1
    assert got == [bytes([k]) for k in range(10)]


def test_the_lockstep_clock_counts_ticks_from_the_wall_clocks_epoch_time():
    before = time.time_ns() // 1000
    clock = LockstepClock(2.5e-3)
    after = time.time_ns() // 1000
    assert clock.lockstep is True
    assert clock.ticks == 0 and clock.monotonic() == 0.0
    assert before <= clock.us() <= after
    start = clock.us()
    for _ in range(4):
        clock.advance()
    assert clock.ticks == 4
    assert clock.us() == start + 4 * 2500
    assert clock.monotonic() == pytest.approx(4 * 2.5e-3, abs=1e-15)
    clock.sleep_until(1e9)  # the rounds are the time: returns at once
    assert clock.ticks == 4
    # a tick is a whole number of microseconds (rounded, not truncated)
    rounded = LockstepClock(0.0009999999)
    rounded.advance()
    assert rounded.us() - rounded._start_us == 1000


def test_the_wall_clock_reads_the_epoch_and_the_monotonic_clock_and_sleeps():
    clock = WallClock()
    assert clock.lockstep is False
    before = time.time_ns() // 1000
    now = clock.us()
    assert before <= now <= time.time_ns() // 1000
    before = time.monotonic()
    now = clock.monotonic()
    assert before <= now <= time.monotonic()
    target = time.monotonic() + 0.02
    clock.sleep_until(target)
    assert time.monotonic() >= target  # at least until then
    clock.sleep_until(time.monotonic() - 10.0)  # a time passed: no wait, no error


def _full_collections():
    """A gc callback and the list of the generations it saw collected."""
    seen = []

    def callback(phase, info):
        if phase == "start":
            seen.append(info["generation"])

    return seen, callback


def test_the_collector_pauses_for_a_trial_and_collects_after_it_when_asked():
    seen, callback = _full_collections()
    gc.callbacks.append(callback)
    try:
        pause_collector()
        assert not gc.isenabled()
        resume_collector(collect=False)
        assert gc.isenabled()
        assert 2 not in seen  # no full collection asked
        pause_collector()
        resume_collector()  # collects by default
        assert gc.isenabled()
        assert 2 in seen
    finally:
        gc.callbacks.remove(callback)
        gc.enable()


def test_open_lcm_gives_the_bus_and_a_refusal_in_one_line(monkeypatch):
    assert open_lcm("memq://").get_lcm_url() == "memq://"

    def refuse(url):
        raise RuntimeError("Failed to\n   initialize  LCM")

    monkeypatch.setattr(protocol, "DrakeLcm", refuse)
    with pytest.raises(
        InputError, match=exactly("lcm.url 'udpm://x': Failed to initialize LCM")
    ):
        open_lcm("udpm://x")


class _ProbeSocket:
    """A UDP socket that records connect() and fails it when told."""

    connected: list = []
    error: Exception | None = None

    def __init__(self, family, kind):
        assert (family, kind) == (socket.AF_INET, socket.SOCK_DGRAM)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def connect(self, address):
        _ProbeSocket.connected.append(address)
        if _ProbeSocket.error is not None:
            raise _ProbeSocket.error


@pytest.fixture
def probe_socket(monkeypatch):
    _ProbeSocket.connected, _ProbeSocket.error = [], None
    monkeypatch.setattr(protocol.socket, "socket", _ProbeSocket)
    return _ProbeSocket


def test_check_bus_looks_the_group_up_as_a_route(probe_socket):
    check_bus("memq://")  # in-process: nothing to look up
    assert probe_socket.connected == []
    check_bus("udpm://239.255.76.67:7668?ttl=0")
    check_bus("udpm://239.255.76.68")  # LCM's port by default
    assert probe_socket.connected == [("239.255.76.67", 7668), ("239.255.76.68", 7667)]


def test_check_bus_refuses_a_group_without_a_route_in_one_line(probe_socket):
    probe_socket.error = OSError(101, "Network is unreachable")
    with pytest.raises(
        InputError,
        match=exactly(
            "LCM at udpm://239.255.76.67:7667?ttl=0: no route to the multicast "
            "group 239.255.76.67 ([Errno 101] Network is unreachable); the other "
            "process would receive nothing. Add one: ip route add 224.0.0.0/4 dev "
            "lo (one machine) or dev <the robot's interface>"
        ),
    ):
        check_bus("udpm://239.255.76.67:7667?ttl=0")
    probe_socket.error = None
    with pytest.raises(InputError, match="no route to the multicast group 239.1.1.1"):
        check_bus("udpm://239.1.1.1:port")  # not a port: refused, not a traceback


def test_check_bus_passes_a_group_with_a_route():
    check_bus("udpm://127.0.0.1:7667")  # a UDP connect to loopback always routes


def test_check_lcm_settings_refuses_what_neither_program_runs():
    scenario = short_scenario(1)
    check_lcm_settings(scenario, 7)
    with pytest.raises(
        InputError,
        match=exactly("lcm.torque_limits_nm lists 7 limits for an arm of 6 joints"),
    ):
        check_lcm_settings(scenario, 6)
    scenario.period_knowledge = "oracle-phase"
    with pytest.raises(
        InputError,
        match=exactly(
            "scilc hardware and robot-sim take period_knowledge 'oracle', "
            "'predicted' or 'online', not 'oracle-phase' (no robot is told the "
            "human's phase map before a trial)"
        ),
    ):
        check_lcm_settings(scenario, 7)


def test_check_lcm_settings_refuses_disturbances():
    from scilc_drake.experiments.scenario_fields import with_fields

    scenario = with_fields(
        short_scenario(1), {"disturbances.force_sensor.enabled": True}
    )
    assert scenario.disturbance_blocks()
    with pytest.raises(
        InputError,
        match=exactly(
            "scilc hardware and robot-sim take no disturbances blocks (the force "
            "is estimated from tau_ext, with lcm.external_torque_noise_nm)"
        ),
    ):
        check_lcm_settings(scenario, 7)


# ---- the UDP reader of one channel, on a socket that replays datagrams ---------
def lcm_datagram(channel: bytes, payload: bytes, sequence: int = 0) -> bytes:
    """LCM's short-message datagram: "LC02", a 4-byte sequence number, the
    channel and a NUL, the payload."""
    return b"LC02" + sequence.to_bytes(4, "big") + channel + b"\0" + payload


class _ReplaySocket:
    """A socket whose recv() gives the datagrams of ``script`` in turn
    (an exception in it is raised), then OSError (closed)."""

    script: list = []
    made: list = []

    def __init__(self, family, kind, proto):
        assert (family, kind, proto) == (
            socket.AF_INET,
            socket.SOCK_DGRAM,
            socket.IPPROTO_UDP,
        )
        self.options, self.bound, self.timeout, self.closed = {}, None, None, False
        script = _ReplaySocket.script
        self._script = None if script is None else list(script)
        _ReplaySocket.made.append(self)

    def setsockopt(self, level, name, value):
        self.options[(level, name)] = value

    def bind(self, address):
        self.bound = address

    def settimeout(self, timeout):
        self.timeout = timeout

    def recv(self, size):
        assert size >= 65507  # the largest UDP payload over IPv4
        if self._script is None:  # a quiet bus: every recv() times out
            time.sleep(1e-3)
            raise TimeoutError
        if not self._script:
            raise OSError("closed")
        item = self._script.pop(0)
        if isinstance(item, Exception):
            raise item
        return item

    def close(self):
        self.closed = True


def test_the_udp_reader_hands_over_its_channels_payloads(monkeypatch):
    _ReplaySocket.made = []
    _ReplaySocket.script = [
        lcm_datagram(b"PANDA_STATUS", b"first", 1),
        TimeoutError(),  # nothing came in 0.1 s: it reads on
        lcm_datagram(b"PANDA_COMMAND", b"another channel", 2),
        lcm_datagram(b"PANDA_STATUSX", b"a longer name", 3),
        b"LC03" + lcm_datagram(b"PANDA_STATUS", b"not LCM's magic")[4:],
        b"LC02\0\0\0\x01",  # too short to hold a channel
        b"LC02\0\0\0\x01" + b"PANDA_STATUS",  # no NUL after the channel
        lcm_datagram(b"PANDA_STATUS", b"", 4),  # an empty payload is one
        lcm_datagram(b"PANDA_STATUS", b"x\0y", 5),
    ]
    monkeypatch.setattr(protocol.socket, "socket", _ReplaySocket)
    got = []
    reader = UdpmChannelReader(
        "udpm://239.255.76.67:7670?ttl=0", "PANDA_STATUS", got.append
    )
    reader._thread.join(timeout=30)  # the script's end: recv() raises OSError
    assert not reader._thread.is_alive()
    assert got == [b"first", b"", b"x\0y"]
    assert reader.datagrams == 3
    (sock,) = _ReplaySocket.made
    assert sock.bound == ("", 7670)
    # membership of the group on any interface (struct ip_mreq)
    membership = sock.options[(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP)]
    assert membership == bytes([239, 255, 76, 67, 0, 0, 0, 0])
    assert sock.options[(socket.SOL_SOCKET, socket.SO_REUSEADDR)]
    assert sock.options[(socket.SOL_SOCKET, socket.SO_REUSEPORT)]
    assert sock.timeout is not None and sock.timeout > 0  # stop() is heard
    # room for a second of a 1 kHz stream of statuses (~0.6 kB each) behind
    assert sock.options[(socket.SOL_SOCKET, socket.SO_RCVBUF)] >= 1 << 20
    assert reader._thread.daemon  # a process's exit does not wait for it
    reader.stop()
    assert sock.closed


def test_the_udp_reader_stops_when_asked(monkeypatch):
    _ReplaySocket.made = []
    _ReplaySocket.script = None  # nothing ever comes
    monkeypatch.setattr(protocol.socket, "socket", _ReplaySocket)
    reader = UdpmChannelReader("udpm://239.255.76.67:7667", "C", lambda data: None)
    reader.stop()
    assert not reader._thread.is_alive()
    assert _ReplaySocket.made[0].closed
    assert reader.datagrams == 0
