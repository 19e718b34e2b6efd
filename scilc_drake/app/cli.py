"""The ``scilc`` entry point (:func:`main`): a subcommand's handler run, its
outcome turned into an exit status.

Bad input gets one line on stderr and exit status 2, never a traceback; a run
that diverges gets one line and exit status 1, its completed iterations kept;
Ctrl-C one line saying how to resume (130); a bug in scilc its traceback and
exit status 3. ``scilc learn`` goes to :mod:`scilc_drake.app.learn` before
anything imports Drake. The parser is :mod:`scilc_drake.app.cli_parser`, the
handlers :mod:`scilc_drake.app.cli_runs` and :mod:`scilc_drake.app.cli_studies`.
"""

import errno
import logging
import os
import signal
import sys
import threading

from scilc_drake.app.cli_common import (
    EXIT_BAD_INPUT,
    EXIT_DIVERGED,
    EXIT_INTERNAL,
    Terminated,
    one_line,
    raise_terminated,
    report_internal_error,
)
from scilc_drake.app.cli_parser import build_parser
from scilc_drake.app.cli_runs import (
    analyze_scenario,
    plot_run,
    run_simulation,
    show_scenario,
)
from scilc_drake.app.cli_studies import run_reproduce, run_robustness, run_sweep
from scilc_drake.core.errors import InputError


def _robot_process(args) -> int:
    """scilc robot-sim / scilc hardware (scilc_drake.hardware)."""
    from scilc_drake.app.robot_process import run_robot_process

    return run_robot_process(args)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else [str(a) for a in argv]
    if threading.current_thread() is not threading.main_thread():
        return _main(argv)  # (signals reach the main thread only)
    previous = signal.signal(signal.SIGTERM, raise_terminated)
    try:
        return _main(argv)
    finally:
        signal.signal(signal.SIGTERM, previous)


def _main(argv: list[str]) -> int:
    if argv[:1] == ["learn"]:  # before anything that imports Drake
        from scilc_drake.app.learn import main as learn_main

        return learn_main(argv[1:])
    from scilc_drake.experiments.experiment import RunStoppedError

    try:
        args = build_parser().parse_args(argv)
        # Drake's log follows the tool's verbosity: its warnings are shown,
        # except with --quiet (errors only).
        if getattr(args, "quiet", False):
            logging.getLogger("drake").setLevel(logging.ERROR)
            logging.getLogger("scilc_drake").setLevel(logging.ERROR)  # repairs
        handlers = {
            "sim1": run_simulation,
            "sim2": run_simulation,
            "reproduce": run_reproduce,
            "show-scenario": show_scenario,
            "analyze": analyze_scenario,
            "plot": plot_run,
            "robustness": run_robustness,
            "sweep": run_sweep,
            "robot-sim": _robot_process,
            "hardware": _robot_process,
        }
        return handlers[args.command](args)
    except InputError as error:  # bad input: options, scenario values, files
        print(f"scilc: error: {one_line(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except RunStoppedError as error:  # diverged, or left the joint limits
        print(
            f"scilc: stopped: {error}; the iterations before it are saved",
            file=sys.stderr,
        )
        return EXIT_DIVERGED
    except KeyboardInterrupt as stop:
        command = getattr(locals().get("args"), "command", None)
        hint = {
            "reproduce": "run it again with --resume to keep the runs already finished",
            "robustness": "run it again with --resume to keep the runs already finished",
            "sim1": "resume with --resume DIR",
            "sim2": "resume with --resume DIR",
            "hardware": "stopped commanding (the driver's fallback holds the arm); "
            "resume with --resume DIR",
            "robot-sim": "its --report holds the trials before",
            "sweep": "run the same command again to run the cells not finished",
        }.get(command, "nothing was left half-written")
        if isinstance(stop, Terminated):
            print(f"scilc: terminated; {hint}", file=sys.stderr)
            return 128 + signal.SIGTERM
        print(f"scilc: interrupted; {hint}", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `scilc show-scenario sim1 | head`: the reader left
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except SystemExit as error:  # pydrake raises Drake's failed assertions so
        if not str(error.code).startswith("Failure at"):
            raise
        print(str(error.code), file=sys.stderr)
        print(
            "scilc: internal error (Drake's assertion above failed: a check scilc "
            "should have made first)",
            file=sys.stderr,
        )
        return EXIT_INTERNAL
    except OSError as error:
        # a path the user gave that the system cannot even look up (every
        # reader and writer meets it first at a stat or an open)
        if error.errno != errno.ENAMETOOLONG:
            return report_internal_error("scilc")
        print(f"scilc: error: {path_too_long(error)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception:  # not the user's input: a bug in scilc, reported as one
        return report_internal_error("scilc")


def path_too_long(error: OSError) -> str:
    """One line for ENAMETOOLONG: the path (cut) and what the system said."""
    name = str(error.filename) if error.filename is not None else "a path"
    shown = name if len(name) <= 80 else f"{name[:60]}...{name[-17:]}"
    return (
        f"{shown}: the path or one of its names is longer than this system "
        f"allows ({len(name):,} characters; {error.strerror})"
    )


if __name__ == "__main__":
    sys.exit(main())
