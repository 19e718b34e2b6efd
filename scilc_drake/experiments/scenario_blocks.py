"""The blocks a scenario is made of: plain dataclasses, one per concern.

A scenario (:mod:`scilc_drake.experiments.scenarios`) is nested the way
Drake's ``hardware_sim`` scenario is: ``ilc`` (alignment, law, memory, grid,
filters), ``periods`` (Td, the schedule of T_i, how a trial varies),
``period_knowledge`` (what the robot knows of T_i while a trial runs),
``simulator`` (Drake's own :class:`~pydrake.systems.analysis.SimulatorConfig`),
and each simulation's own blocks (Simulation I's ``plant`` and ``task``;
Simulation II's ``human``, ``robot``, ``controller``, ``task``,
``visualization`` and ``disturbances``). The comment above each field is its
documentation: ``scilc show-scenario`` prints it above the field.

Each block checks its own fields (:meth:`validate`, naming ``block.field``);
the scenario checks what spans blocks (the grid against Td, the learning rates
against m, the resources a run needs).
"""

import copyreg
import dataclasses
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.analysis import GetIntegrationSchemes, SimulatorConfig

from scilc_drake.core.errors import ConfigError
from scilc_drake.core.ilc.config import METHODS, IlcConfig  # noqa: F401 (re-exported)
from scilc_drake.core.task_space import TASK_SPACES
from scilc_drake.core.trajectories import TaskPath, first_reference, human_desired
from scilc_drake.core.yaml_safety import shorten
from scilc_drake.experiments.checks import (
    INTEGRATOR_ACCURACY_RANGE,
    MIN_PERIOD_S,
    MIN_TIME_STEP_S,
    ScenarioError,
    check_choice,
    check_rate,
    check_time,
)
from scilc_drake.experiments.disturbances import DISTURBANCES
from scilc_drake.experiments.periods import (
    PERIOD_SCHEDULES,
    VARIATIONS,
    Gaussian,
    Listed,
    Speed,
    Warp,
)


def check_integer(name: str, value, low: int, high: int | None = None) -> None:
    """An int (not a bool) in [low, high]; ScenarioError naming ``name``."""
    if (
        not isinstance(value, int)
        or isinstance(value, bool)
        or value < low
        or (high is not None and value > high)
    ):
        span = f"in [{low}, {high}]" if high is not None else f">= {low}"
        raise ScenarioError(
            f"{name} must be an integer {span}, got {shorten(repr(value))}"
        )


def check_finite(name: str, value) -> None:
    if not np.all(np.isfinite(value)):
        raise ScenarioError(f"{name} must be finite")


def check_positive_diagonal(name: str, diagonal, size: int = 2) -> None:
    """A diagonal gain matrix is positive definite iff every entry is positive."""
    values = list(diagonal)
    if len(values) != size:
        raise ScenarioError(
            f"{name} needs {size} diagonal entries (one per task coordinate), "
            f"got {len(values)}"
        )
    if any(not np.isfinite(v) or v <= 0 for v in values):
        raise ScenarioError(
            f"{name} must be positive definite (entries > 0), got {values}"
        )


# ---- shared blocks -----------------------------------------------------------------
@dataclass
class IlcSpec(IlcConfig):
    """The learning: the core's ILC configuration (alignment, law, memory,
    grid, filters; :class:`~scilc_drake.core.ilc.config.IlcConfig`) and how
    a simulation samples it."""

    # learner and loggers sampling period (s); 0 samples once per integrator step
    sample_period_s: float = 0.0

    def validate(
        self,
        block: str = "ilc",
        desired_period_s: float | None = None,
        signal: str | None = None,
    ) -> None:
        """The core's rules of the block (ScenarioError naming the field), and
        the sampling period's."""
        try:
            super().validate(block, desired_period_s, signal)
        except ConfigError as error:
            raise ScenarioError(str(error)) from None
        check_time(
            f"{block}.sample_period_s", self.sample_period_s, MIN_TIME_STEP_S, True
        )


@dataclass
class PeriodsSpec:
    """The trials' periods: Td, the schedule of T_i, how a trial varies."""

    # Td (s), the desired task's period
    desired_period_s: float = 10.0
    # T_1, T_2, ...: !Gaussian {mean_s, std_s} (T_i ~ N(mean_s, std_s), drawn
    # from the seed), !Table1 {} (the paper's Table I) or !Listed {periods_s}
    # (one per iteration at least); or the name alone (gaussian, table1)
    schedule: object = field(default_factory=Gaussian)
    # how an iteration varies: !Speed {} (another pace), !Truncation {} (cut
    # short or run long) or !Warp {size, harmonics} (the pace changes within
    # the trial); or the name alone (speed, truncation, warp)
    variation: object = field(default_factory=Speed)

    def __setattr__(self, name: str, value) -> None:
        """``schedule`` and ``variation`` may be set by name: the variant with
        its defaults (the variant already there when it is that one)."""
        registry = _PERIOD_VARIANTS.get(name)
        if registry is not None and isinstance(value, str):
            current = self.__dict__.get(name)
            if getattr(current, "name", None) == value:
                value = current
            else:
                try:
                    value = registry.variant(value, f"periods.{name}")
                except ConfigError as error:
                    raise ScenarioError(str(error)) from None
        super().__setattr__(name, value)

    def validate(self) -> None:
        check_time("periods.desired_period_s", self.desired_period_s, MIN_PERIOD_S)
        for name, registry in _PERIOD_VARIANTS.items():
            try:
                variant = registry.variant(getattr(self, name), f"periods.{name}")
            except ConfigError as error:
                raise ScenarioError(str(error)) from None
            variant.validate(f"periods.{name}")

    @property
    def warp_size(self) -> float:
        """The trials' warp size (the !Warp variation's; 0 for a uniform pace;
        set only under !Warp)."""
        return float(self.variation.size)

    @warp_size.setter
    def warp_size(self, value: float) -> None:
        self._warp().size = value

    @property
    def warp_harmonics(self) -> int:
        """The harmonics K a trial's phase map has (the !Warp variation's; the
        default K otherwise: a learner told a phase map is sized for it)."""
        return int(self.variation.harmonics)

    @warp_harmonics.setter
    def warp_harmonics(self, value: int) -> None:
        self._warp().harmonics = value

    def _warp(self) -> Warp:
        if not isinstance(self.variation, Warp):
            name = getattr(self.variation, "name", "?")
            raise ScenarioError(
                f"periods.variation is {name!r} (!{type(self.variation).__name__}), "
                "which has no warp: set periods.variation to warp first"
            )
        return self.variation

    @property
    def listed_s(self) -> list[float]:
        """The listed periods (the !Listed schedule's), or none; setting them
        makes the schedule !Listed."""
        return list(getattr(self.schedule, "periods_s", []))

    @listed_s.setter
    def listed_s(self, periods_s: list[float]) -> None:
        self.schedule = Listed(list(periods_s))


_PERIOD_VARIANTS = {"schedule": PERIOD_SCHEDULES, "variation": VARIATIONS}
for _name, _registry in _PERIOD_VARIANTS.items():
    _registry.type_field(
        next(f for f in dataclasses.fields(PeriodsSpec) if f.name == _name)
    )


# ---- the simulator: Drake's own SimulatorConfig -------------------------------------
def simulator_config(accuracy: float) -> SimulatorConfig:
    """The scenarios' integrator: error-controlled RK3 with steps of at most 0.1 s."""
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        accuracy=accuracy,
        max_step_size=0.1,
        use_error_control=True,
    )


# SimulatorConfig is a C++ struct (its fields have no comments in Python):
# show-scenario prints these above them
SIMULATOR_COMMENTS = {
    "integration_scheme": "the integrator (Drake's GetIntegrationSchemes())",
    "max_step_size": "the largest step it takes (s)",
    "accuracy": "the error control's target accuracy (relative)",
    "use_error_control": "false: fixed steps of max_step_size",
    "start_time": "a trial starts at t = 0 (s); must be 0",
    "target_realtime_rate": "0: as fast as possible; 1: real time (Meshcat)",
    "publish_every_time_step": "publish at every step (loggers sample anyway)",
}
IMPLICIT_SCHEMES = ("implicit_euler", "radau1", "radau3", "velocity_implicit_euler")


def simulator_fields(config: SimulatorConfig) -> dict:
    """The config's fields by name (SimulatorConfig has no == of its own)."""
    return {f.name: getattr(config, f.name) for f in config.__fields__}


def validate_simulator(config: SimulatorConfig) -> None:
    check_choice(
        "simulator.integration_scheme",
        config.integration_scheme,
        tuple(GetIntegrationSchemes()),
    )
    check_time("simulator.max_step_size", config.max_step_size, MIN_TIME_STEP_S)
    low, high = INTEGRATOR_ACCURACY_RANGE
    if not np.isfinite(config.accuracy) or not low <= config.accuracy <= high:
        raise ScenarioError(
            f"simulator.accuracy must be in [{low:g}, {high:g}], got {config.accuracy}"
        )
    if config.start_time != 0.0:
        raise ScenarioError(
            f"simulator.start_time must be 0 (every trial starts at t = 0), got "
            f"{config.start_time}"
        )
    rate = config.target_realtime_rate
    if not np.isfinite(rate) or rate < 0:
        raise ScenarioError(
            f"simulator.target_realtime_rate must be >= 0 (0: as fast as possible), "
            f"got {rate}"
        )


def _reduce_simulator_config(config: SimulatorConfig):
    return (_make_simulator_config, (simulator_fields(config),))


def _make_simulator_config(fields: dict) -> SimulatorConfig:
    return SimulatorConfig(**fields)


# a scenario copies and pickles whole (a Dask worker, a process pool)
copyreg.pickle(SimulatorConfig, _reduce_simulator_config)


# ---- Simulation I's blocks -----------------------------------------------------------
@dataclass
class Sim1PlantSpec:
    """The plant dx/dt = a sin x + b cos x + B u, y = C x, eq. (15)."""

    # a and b
    sin_coefficient: float = 0.5
    cos_coefficient: float = 0.8
    # B and C
    input_gain: float = 12.0
    output_gain: float = 0.05
    # x(0)
    initial_state: float = 0.0

    def validate(self) -> None:
        for f in dataclasses.fields(self):
            check_finite(f"plant.{f.name}", getattr(self, f.name))


@dataclass
class Sim1TaskSpec:
    """What the output should follow."""

    # y_d as data: a CSV (header time_s,y; samples over [0, Td]); empty is the
    # paper's y_d(t) = sin(0.5 pi t) + sin(2 pi t / 7)
    desired_output_csv: str = ""


# ---- Simulation II's blocks ----------------------------------------------------------
@dataclass
class HumanSpec:
    """The human partner: a spring K_h towards the path they want."""

    # the diagonal of K_h (N/m), one entry per task coordinate
    stiffness: list[float] = field(default_factory=lambda: [0.12, 0.14])
    # X_h, the human's desired path, in task time and task coordinates;
    # untagged: an ellipse, or !LissajousTrajectory {...}
    path: TaskPath = field(default_factory=human_desired)

    def validate(self, dimension: int) -> None:
        check_positive_diagonal("human.stiffness", self.stiffness, dimension)
        self.path.validate("human.path", dimension)


@dataclass
class ImpedanceControllerSpec:
    """The robot's impedance controller: the model (7) and how it is held."""

    # the diagonals of K_p (N/m) and K_v (N s/m), one entry per task coordinate
    stiffness: list[float] = field(default_factory=lambda: [20.0, 30.0])
    damping: list[float] = field(default_factory=lambda: [6.8, 7.5])
    # Lambda (1/s): how fast the controller pulls the arm onto the model (7) at a
    # trial's start; it fades (time constant constraint_settle_s) to
    # holding_rate, which only has to hold z = 0 once it is reached
    constraint_rate: float = 100.0
    holding_rate: float = 10.0
    constraint_settle_s: float = 0.1
    # redundant arms: the null-space posture term's stiffness (1/s^2) and damping
    # (1/s), pulling towards the start posture without disturbing the task
    posture_stiffness: float = 25.0
    posture_damping: float = 10.0
    # the run stops when the smallest singular value of J (m/rad) falls below this
    singular_value_min: float = 1e-3

    def validate(self, dimension: int) -> None:
        for name in ("stiffness", "damping"):
            check_positive_diagonal(
                f"controller.{name}", getattr(self, name), dimension
            )
        check_rate("controller.constraint_rate", self.constraint_rate)
        check_rate("controller.holding_rate", self.holding_rate)
        check_time(
            "controller.constraint_settle_s", self.constraint_settle_s, MIN_TIME_STEP_S
        )
        if not 0 < self.holding_rate <= self.constraint_rate:
            raise ScenarioError(
                "controller.holding_rate must be in (0, controller.constraint_rate], "
                f"got {self.holding_rate}"
            )
        for name in ("posture_stiffness", "posture_damping", "singular_value_min"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ScenarioError(f"controller.{name} must be >= 0, got {value}")


@dataclass
class Sim2TaskSpec:
    """The task: its coordinates, where it starts, the robot's first reference."""

    # task coordinates: world axes 'xz' (the paper's plane), 'xy', 'yz' or 'xyz'
    space: str = "xz"
    # A: every trial starts here, at rest (m, task coordinates)
    start_point_m: list[float] = field(default_factory=lambda: [0.6, 0.0])
    # X_r(1), the robot's reference in the first trial (task time and
    # coordinates; untagged: an ellipse, or !LissajousTrajectory {...})
    first_reference: TaskPath = field(default_factory=first_reference)

    def validate(self) -> int:
        """The checks; returns the task's dimension."""
        check_choice("task.space", self.space, TASK_SPACES)
        dimension = len(self.space)
        self.first_reference.validate("task.first_reference", dimension)
        if len(self.start_point_m) != dimension:
            raise ScenarioError(
                f"task.start_point_m needs {dimension} entries for the {self.space} "
                f"task, got {len(self.start_point_m)}"
            )
        check_finite("task.start_point_m", self.start_point_m)
        return dimension


@dataclass
class VisualizationSpec:
    """What Meshcat draws (scilc sim2 --meshcat)."""

    # the force arrow's length per newton (m/N)
    force_arrow_m_per_n: float = 10.0

    def validate(self) -> None:
        value = self.force_arrow_m_per_n
        if not np.isfinite(value) or value <= 0:
            raise ScenarioError(
                f"visualization.force_arrow_m_per_n must be positive, got {value}"
            )


def disturbances_block(registry: dict | None = None) -> type:
    """The ``disturbances`` block: one field per registered disturbance, named
    as the registry names it, in its order (``registry``: DISTURBANCES)."""
    registry = DISTURBANCES if registry is None else registry
    block = dataclasses.make_dataclass(
        "DisturbancesSpec",
        [
            (name, typing.Optional[kind], field(default=None))  # noqa: UP045 (Drake's YAML reads typing.Optional)
            for name, kind in registry.items()
        ],
        namespace={
            "__doc__": "What disturbs what the robot measures: each one given is "
            "on (null or left out: off, the paper)."
        },
    )
    block.__module__ = __name__
    return block


DisturbancesSpec = disturbances_block()


# the Panda's joint torque limits (N m, Franka's datasheet) and its torque
# rate limit (libfranka's kMaxTorqueRate, N m / s)
PANDA_TORQUE_LIMITS_NM = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
PANDA_TORQUE_RATE_LIMIT = 1000.0
# Drake's default LCM URL (DrakeLcmParams), local to the machine (ttl=0)
DEFAULT_LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
LCM_URL_SCHEMES = ("udpm://", "memq://")


# LCM's udpm options (lcm_udpm.c); others are refused rather than ignored
LCM_URL_OPTIONS = ("ttl", "recv_buf_size")
MAX_LCM_URL_CHARS = 256


def check_lcm_url(url: str) -> None:
    """``memq://`` or ``udpm://GROUP:PORT[?ttl=N&recv_buf_size=B]`` with an
    IPv4 multicast GROUP (224.0.0.0/4) and a PORT in 1-65535: LCM takes a
    malformed one with a message of its own in C and then delivers nothing
    (or blocks in a self test for seconds); refused here in one line."""
    import ipaddress

    def bad(why: str) -> ScenarioError:
        shown = url if len(url) <= 80 else url[:77] + "..."
        return ScenarioError(
            f"lcm.url {shown!r}: {why} (memq://, or udpm://GROUP:PORT?ttl=0 with "
            "a multicast group, e.g. udpm://239.255.76.67:7667?ttl=0)"
        )

    if not isinstance(url, str) or len(url) > MAX_LCM_URL_CHARS:
        raise bad("not a URL of at most 256 characters")
    if url == "memq://":
        return
    if not url.isascii():  # str.isdigit() and int() take other scripts' digits
        raise bad("must be ASCII (digits 0-9)")
    if not url.startswith("udpm://"):
        raise bad(f"the scheme must be one of {', '.join(LCM_URL_SCHEMES)}")
    address, _, query = url.removeprefix("udpm://").partition("?")
    group, colon, port = address.rpartition(":")
    if not colon or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise bad("needs a port in 1-65535 after the group")
    try:
        multicast = ipaddress.IPv4Address(group).is_multicast
    except ValueError:
        multicast = False
    if not multicast:
        raise bad(f"{group!r} is not an IPv4 multicast group (224.0.0.0/4)")
    for option in filter(None, query.split("&")):
        key, equals, value = option.partition("=")
        if key not in LCM_URL_OPTIONS or not equals or not value.isdigit():
            raise bad(f"option {option!r}: LCM takes {', '.join(LCM_URL_OPTIONS)}=N")
        if key == "ttl" and int(value) > 255:
            raise bad("ttl is at most 255")


# no arm commanded over this block holds more at a joint (a Panda's largest
# is 87 N m, a UR10's 330): a larger limit is a typo, not a robot
MAX_JOINT_TORQUE_NM = 1000.0


@dataclass
class LcmSpec:
    """The robot over LCM (scilc robot-sim, scilc hardware): the bus, the
    channels, the rates and the safety limits (Drake's lcm_buses style; the
    channels are drake-franka-driver's)."""

    # the LCM URL both processes use (udpm://GROUP:PORT?ttl=0, or memq:// in
    # one process)
    url: str = DEFAULT_LCM_URL
    # the driver's channels, and the project's own trial trigger (start, end)
    status_channel: str = "PANDA_STATUS"
    command_channel: str = "PANDA_COMMAND"
    trial_channel: str = "SCILC_TRIAL"
    # the driver's loop rate: status out, commands in (Hz)
    rate_hz: float = 1000.0
    # a command older than this is dropped by the driver (its --expire_sec)
    expire_s: float = 0.1
    # the driver's fallback joint damping after an expired command (N m s / rad)
    fallback_damping: float = 5.0
    # no status for this long: scilc hardware stops commanding and exits
    watchdog_s: float = 0.1
    # the human's force from tau_ext: the low-pass cutoff (Hz)
    force_filter_cutoff_hz: float = 30.0
    # robot-sim: the noise of its external-torque estimate (N m per joint)
    external_torque_noise_nm: float = 0.0
    # the command's limits: per joint (N m, the Panda's) and its rate (N m / s)
    torque_limits_nm: list[float] = field(
        default_factory=lambda: list(PANDA_TORQUE_LIMITS_NM)
    )
    torque_rate_limit_nm_per_s: float = PANDA_TORQUE_RATE_LIMIT
    # robot-sim: the rest between the controller's 'ready' and the next start
    rest_s: float = 0.2
    # how long either process waits for the other (s)
    wait_s: float = 60.0

    def validate(self) -> None:
        check_lcm_url(self.url)
        channels = (self.status_channel, self.command_channel, self.trial_channel)
        for name, channel in zip(
            ("status_channel", "command_channel", "trial_channel"),
            channels,
            strict=True,
        ):
            if not channel or not channel.isprintable() or len(channel) > 63:
                raise ScenarioError(f"lcm.{name} must be 1-63 printable characters")
        if len(set(channels)) != 3:
            raise ScenarioError("lcm's three channels must differ")
        ranges = {
            "rate_hz": (10.0, 10000.0),
            "expire_s": (1e-3, 10.0),
            "fallback_damping": (0.0, 1e3),
            "watchdog_s": (1e-3, 10.0),
            "force_filter_cutoff_hz": (0.1, 1e3),
            "external_torque_noise_nm": (0.0, 100.0),
            "torque_rate_limit_nm_per_s": (1.0, 1e6),
            "rest_s": (0.0, 60.0),
            "wait_s": (0.1, 3600.0),
        }
        for name, (low, high) in ranges.items():
            value = getattr(self, name)
            if not (np.isfinite(value) and low <= value <= high):
                raise ScenarioError(
                    f"lcm.{name} must be in [{low:g}, {high:g}], got {value}"
                )
        limits = np.asarray(self.torque_limits_nm, dtype=float)
        if (
            limits.ndim != 1
            or not limits.size
            or not np.all(np.isfinite(limits) & (limits > 0))
        ):
            raise ScenarioError("lcm.torque_limits_nm must be positive, one per joint")
        if np.any(limits > MAX_JOINT_TORQUE_NM):
            raise ScenarioError(
                f"lcm.torque_limits_nm must be at most {MAX_JOINT_TORQUE_NM:g} N m "
                f"per joint (the Panda's are 87 and 12), got {float(limits.max()):g}"
            )
        if self.wait_s <= self.rest_s:
            raise ScenarioError(
                f"lcm.wait_s ({self.wait_s:g} s) must be longer than lcm.rest_s "
                f"({self.rest_s:g} s): the controller would stop waiting for a "
                "trial's start while the robot still rests before it"
            )
        tick_s = 1.0 / self.rate_hz
        for name in ("expire_s", "watchdog_s"):
            if getattr(self, name) < 2 * tick_s:
                raise ScenarioError(
                    f"lcm.{name} must be at least two ticks of lcm.rate_hz "
                    f"({2 * tick_s:g} s)"
                )
        if self.force_filter_cutoff_hz >= self.rate_hz / 2:
            raise ScenarioError(
                "lcm.force_filter_cutoff_hz must be below half of lcm.rate_hz"
            )
