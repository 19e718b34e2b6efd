"""``scilc robot-sim`` and ``scilc hardware``: the two processes of the robot
over LCM (scilc_drake.hardware), or both in one with
``hardware --with-robot-sim``."""

from __future__ import annotations

import sys
from pathlib import Path

from scilc_drake.app.cli_common import EXIT_DIVERGED, UsageError, draw_run
from scilc_drake.core.results import check_output_file, write_json
from scilc_drake.hardware.protocol import LcmRobotError


def _scenario(args):
    from scilc_drake.experiments.run_folder import load_checkpoint
    from scilc_drake.experiments.scenario_files import load_scenario, parse_scenario

    checkpoint = None
    if getattr(args, "resume", None) is not None:
        if args.force:
            raise UsageError("--resume continues the run in DIR; drop --force")
        if args.scenario is not None:
            raise UsageError("--resume reads the scenario from DIR; drop --scenario")
        scenario_yaml, checkpoint = load_checkpoint(args.resume)
        if checkpoint.summary.get("simulation") != "hardware":
            raise UsageError(
                f"{args.resume} holds a {checkpoint.summary.get('simulation')} run, "
                "not a scilc hardware run"
            )
        scenario = parse_scenario("sim2", scenario_yaml, str(args.resume))
        done = len(checkpoint.summary["iterations"])
        if args.iterations is not None and args.iterations < done:
            raise UsageError(
                f"{args.resume} has run {done} iterations already; "
                f"--iterations {args.iterations} would drop some"
            )
    else:
        scenario = load_scenario("sim2", args.scenario or Path("panda_circle"))
    if args.iterations is not None:
        scenario.iterations = args.iterations
    if args.lcm_url is not None:
        if checkpoint is not None:
            raise UsageError("--resume continues the run as it was; drop --lcm-url")
        scenario.lcm.url = args.lcm_url
    scenario.validate()
    return scenario, checkpoint


def _say(args, text: str) -> None:
    if not args.quiet:
        print(text, file=sys.stderr, flush=True)


def _robot_line(trial: dict) -> str:
    commands = trial["commands"]
    return (
        f"robot-sim: trial {trial['iteration']} ({trial['period']:.4g} s): max_error "
        f"{trial['max_error']:.4g} m, max_force {trial['max_force']:.4g} N; commands "
        f"ok {commands['ok']}, expired {commands['expired']}, none {commands['none']}, "
        f"refused {commands['mode'] + commands['size']}"
    )


def _hardware_line(record: dict) -> str:
    line = (
        f"hardware: trial {record['iteration']} ({record['period']:.4g} s): max_force "
        f"{record['max_force']:.4g} N (from tau_ext); status "
        f"{record['status_rate_hz']:.0f}/s"
    )
    if record["realtime_rate"] is None:  # lockstep: no wall-clock figures
        return line
    return line + (
        f", command period {record['command_period_ms_mean']:.3f} +- "
        f"{record['command_period_ms_std']:.3f} ms, real-time rate "
        f"{record['realtime_rate']:.3f}"
    )


def _run_robot_sim(args, scenario) -> int:
    if scenario.lcm.url.startswith("memq://"):
        raise UsageError(
            "memq:// is in-process: no other process can be the controller; use "
            "scilc hardware --with-robot-sim, or a udpm:// lcm.url"
        )
    from scilc_drake.hardware.protocol import WallClock, check_bus, open_lcm
    from scilc_drake.hardware.robot_sim import RobotSim

    report = (
        None
        if args.report is None
        else check_output_file(args.report, "--report", args.force, suffix=".json")
    )
    check_bus(scenario.lcm.url)
    lcm = open_lcm(scenario.lcm.url)
    robot = RobotSim(scenario, lcm, WallClock(), args.iterations)
    _say(args, f"robot-sim: on {scenario.lcm.url}, waiting for scilc hardware")
    shown = 0
    try:
        for _ in robot.steps():
            if len(robot.reports) > shown:
                _say(args, _robot_line(robot.reports[shown].as_dict()))
                shown += 1
                if report is not None:
                    write_json(report, robot.report())
    finally:
        if report is not None:
            write_json(report, robot.report())
    totals = robot.report()
    _say(
        args,
        f"robot-sim: {len(robot.reports)} trials; expired commands "
        f"{100 * totals['expired_share']:.3g} %",
    )
    return 0


def _run_hardware(args, scenario, checkpoint) -> int:
    from scilc_drake.core.results import check_writable_folder

    out = check_writable_folder(args.out or args.resume or Path("results/hardware"))
    iterations = args.iterations or scenario.iterations
    try:
        return _run_hardware_into(args, scenario, checkpoint, out, iterations)
    except LcmRobotError as error:
        saved = (
            "the iterations before it are saved (resume with --resume DIR)"
            if (out / "checkpoint.npz").is_file()
            else "no trial had finished: nothing to resume"
        )
        raise LcmRobotError(f"{error}; {saved}") from None


def _run_hardware_into(args, scenario, checkpoint, out, iterations) -> int:
    from scilc_drake.hardware.controller import HardwareController
    from scilc_drake.hardware.lockstep import run_lockstep
    from scilc_drake.hardware.protocol import WallClock, check_bus, open_lcm

    if not args.with_robot_sim and scenario.lcm.url.startswith("memq://"):
        raise UsageError(
            "memq:// is in-process: no other process can be the robot; use "
            "--with-robot-sim, or a udpm:// lcm.url"
        )
    if args.with_robot_sim:
        if args.lcm_url is not None and not args.lcm_url.startswith("memq://"):
            raise UsageError("--with-robot-sim runs over memq://; drop --lcm-url")
        hardware, _ = run_lockstep(
            scenario,
            iterations,
            out=out,
            force=args.force,
            resume=checkpoint,
            progress=lambda record: _say(args, _hardware_line(record)),
        )
    else:
        check_bus(scenario.lcm.url)
        lcm = open_lcm(scenario.lcm.url)
        hardware = HardwareController(
            scenario, lcm, WallClock(), iterations, out, checkpoint, args.force
        )
        try:
            _say(args, f"hardware: on {scenario.lcm.url}, waiting for the robot")
            shown = len(hardware.checkpoint.summary["iterations"])
            for _ in hardware.steps():
                records = hardware.checkpoint.summary["iterations"]
                if len(records) > shown:
                    _say(args, _hardware_line(records[shown]))
                    shown += 1
        finally:
            hardware.finish()
    draw_run(out)
    records = hardware.checkpoint.summary["iterations"]
    if not args.quiet and records:
        print(
            f"hardware: {len(records)} iterations -> {out}; last max_force "
            f"{records[-1]['max_force']:.4g} N"
        )
    return 0


def run_robot_process(args) -> int:
    scenario, checkpoint = _scenario(args)
    try:
        if args.command == "robot-sim":
            return _run_robot_sim(args, scenario)
        return _run_hardware(args, scenario, checkpoint)
    except LcmRobotError as error:
        print(f"scilc: stopped: {error}", file=sys.stderr)
        return EXIT_DIVERGED
