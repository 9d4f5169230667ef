"""Command-line entry point ``teleop-asp``.

Every error a user can cause (a bad argument, an unknown scenario, an invalid or unreadable
file, an output directory that cannot be written) ends the command with one line on
standard error, ``teleop-asp: error: ...``, and exit status 2. Anything else is a bug in
teleop-asp and keeps its traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

from .errors import TeleopError

__all__ = ["EXIT_ERROR", "HelpFormatter", "Parser", "build_parser", "main"]

#: Exit status of a command that failed through the user's input (argparse's too).
EXIT_ERROR = 2


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Help that shows every option's default, ``(default: ...)``, unless the help text
    already says it or the default is ``None`` (then the text says what happens)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        if action.default is None or "(default" in text:
            return text
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line (and its subcommands' too)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit with status 2.

        Parameters
        ----------
        message : str
        """
        self.exit(EXIT_ERROR, f"{self.prog}: error: {_one_line(message)} (see {self.prog} -h)\n")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``teleop-asp``.

    Returns
    -------
    argparse.ArgumentParser
        Parser with one subcommand per action.
    """
    parser = Parser(
        prog="teleop-asp",
        description="Bilateral teleoperation over delayed networks.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    sub.add_parser(
        "demo",
        help="the estimator core on simulated signals",
        description="The delay observer and the slave's IEAOB on simulated signals, "
        "against the truth.",
    )
    from .experiment import (
        add_ablate_parser,
        add_analyse_parser,
        add_benchmark_parser,
        add_compare_parsers,
        add_pareto_parser,
        add_parser,
        add_tune_parser,
    )

    add_parser(sub)
    add_compare_parsers(sub)
    add_tune_parser(sub)
    add_ablate_parser(sub)
    add_benchmark_parser(sub)
    add_pareto_parser(sub)
    add_analyse_parser(sub)
    from .identifiability import add_parser as add_identifiability_parser

    add_identifiability_parser(sub)
    from .net import add_parsers as add_net_parsers

    add_net_parsers(sub)
    return parser


def _fail(message: str) -> int:
    print(f"teleop-asp: error: {_one_line(message)}", file=sys.stderr)
    return EXIT_ERROR


def _os_message(exc: OSError) -> str:
    if exc.strerror and exc.filename is not None:
        return f"{exc.filename}: {exc.strerror}"
    return str(exc) or type(exc).__name__


def _missing(exc: ImportError, package: str) -> bool:
    cause = exc.__cause__ if isinstance(exc.__cause__, ImportError) else exc
    return (cause.name or "").partition(".")[0] == package


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``teleop-asp``.

    Parameters
    ----------
    argv : sequence of str or None, optional
        Arguments without the program name; ``None`` reads ``sys.argv``.

    Returns
    -------
    int
        Exit status: 0, or 2 for an error of the user's (printed on one line); 130 when
        interrupted.

    Raises
    ------
    SystemExit
        From argparse: ``--help`` (status 0) or a bad argument (status 2, one line).
    """
    args = build_parser().parse_args(argv)
    try:
        return _dispatch(args)
    except TeleopError as exc:
        return _fail(str(exc))
    except OSError as exc:
        return _fail(_os_message(exc))
    except ImportError as exc:
        if _missing(exc, "optuna"):
            return _fail(str(exc))
        if not _missing(exc, "matplotlib"):
            raise
        return _fail(f"{exc}, or pass --no-plots")
    except KeyboardInterrupt:
        print("teleop-asp: interrupted", file=sys.stderr)
        return 130


def _identifiability(args: argparse.Namespace) -> int:
    from .identifiability import command

    return command(args)


def _net(args: argparse.Namespace) -> int:
    from .net import command

    return command(args)


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "demo":
        from .demo import demo

        return demo(args)
    from . import experiment

    command = {
        "run": experiment.run_command,
        "compare": experiment.compare_command,
        "sweep": experiment.sweep_command,
        "reproduce": experiment.reproduce_command,
        "tune": experiment.tune_command,
        "ablate": experiment.ablate_command,
        "benchmark": experiment.benchmark_command,
        "pareto": experiment.pareto_command,
        "analyse": experiment.analyse_command,
        "identifiability": _identifiability,
        "master": _net,
        "slave": _net,
        "loopback": _net,
    }[args.command]
    return command(args)


if __name__ == "__main__":
    raise SystemExit(main())
