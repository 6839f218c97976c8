"""The ``ncd`` command: one entry point, one subcommand per job; each only parses arguments and calls the library."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import warnings
from collections.abc import Sequence

from ncd_ros import __version__
from ncd_ros.errors import NcdError, one_line


class OneLineArgumentParser(argparse.ArgumentParser):
    """Argument errors as one line (``ncd train: error: ...``) with exit status 2, like every other error."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from ncd_ros.cli import benchmark, data, demo, gait, node_tools, slip, synth

    parser = OneLineArgumentParser(
        prog="ncd",
        description="NCD gait-phase estimation: import recordings, train and evaluate gait models, SLIP demo.",
        epilog="`ncd COMMAND --help` describes each command.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                       parser_class=OneLineArgumentParser)
    for module in (data, gait, synth, demo, node_tools, benchmark, slip):
        module.register(subparsers)
    return parser


class Terminated(BaseException):
    """SIGTERM, raised like Ctrl-C's KeyboardInterrupt so that every writer's cleanup runs (nothing half-written)."""


def _stop(signum: int, frame: object) -> None:
    """The first Ctrl-C or SIGTERM stops the command; later ones are ignored from here on, so that they cannot
    interrupt the clean-up the first one started (a second signal a millisecond later left a bag's staging folder
    behind, or a traceback)."""
    for number in (signal.SIGINT, signal.SIGTERM):
        signal.signal(number, _ignore)
    raise KeyboardInterrupt if signum == signal.SIGINT else Terminated


def _ignore(signum: int, frame: object) -> None:
    """A Python handler that does nothing, not SIG_IGN: a signal that arrived before the switch but is handled after
    it would raise "Signal 15 ignored due to race condition" in the clean-up."""


def _one_line_warning(message, category, filename, lineno, file=None, line=None) -> None:
    print(f"ncd: warning: {one_line(message)}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    handled = [signal.SIGTERM]
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not when started with Ctrl-C ignored
        handled.append(signal.SIGINT)
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {number: signal.signal(number, _stop) for number in handled}
    warnings.showwarning = _one_line_warning
    command = " ".join(filter(None, (args.command, getattr(args, "slip_command", None))))  # as argparse names it
    try:
        return _run(args, command)
    finally:
        # the caller's handlers again (a command run in process), unless a signal stopped it: then the process is
        # ending, and a second signal let through now would kill it with the status of that signal instead
        if signal.getsignal(signal.SIGTERM) is _stop:
            for number, handler in previous.items():
                signal.signal(number, handler)


def _run(args: argparse.Namespace, command: str) -> int:
    """The command, each way it can end as an exit status and at most one line on stderr."""
    try:
        return int(args.run(args) or 0)
    except Terminated:
        print(f"ncd {command}: terminated", file=sys.stderr)
        return 128 + signal.SIGTERM
    except NcdError as error:
        print(f"ncd {command}: error: {one_line(error)}", file=sys.stderr)
    except BrokenPipeError:  # `ncd info MODEL | head`: the reader left; not an error of ours, no message
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # the exit flush must not fail again
        return 0
    except OSError as error:
        print(f"ncd {command}: error: {one_line(error)}", file=sys.stderr)
    except KeyboardInterrupt:
        print(f"ncd {command}: interrupted", file=sys.stderr)
        return 130
    return 2


if __name__ == "__main__":
    sys.exit(main())
