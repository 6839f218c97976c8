#!/usr/bin/env python3
"""Run the README's checked command blocks on a fresh clone, with and without ../shared, and check exit codes.

    .venv/bin/python scripts/check_readme.py            # fresh clones of HEAD: with ../shared, then without
    .venv/bin/python scripts/check_readme.py --static   # no clone, nothing run: every command parses (make test)

A checked block is a fenced ``sh`` block right after a marker comment
``<!-- readme-check: exit=0 no-shared-exit=2 -->``: every command in it must exit with ``exit`` (default 0), or
with ``no-shared-exit`` (default: ``exit``) when ``../shared`` is not beside the clone; a block that starts nodes
is marked ``runs-for=S`` instead: it must still be running after S seconds (then it gets SIGINT). Every ``sh``
block of the Quick start and every block after a "Reproduce" line must be checked. A block runs in the clone in one bash
shell, line by line (so ``NAME=value`` lines carry over, as when a reader pastes the block), and each command's
exit status is recorded. The clone gets ``../shared`` as a symlink to the ``../shared`` of this repository
(never a copy); ``CI`` and ``NCD_WALKING_DIR`` are removed from the environment, so the run is what a newcomer
gets.

The static check resolves each command without running it: ``make TARGET`` must be a Makefile target,
``.venv/bin/ncd ...`` must be accepted by the ``ncd`` argument parser, ``.venv/bin/python SCRIPT ...`` must name
a script of the repository whose options include the given ones. Anything else is refused, so every checked
command stays checkable.
"""

from __future__ import annotations

import argparse
import os
import re
import shlex
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MARKER = re.compile(r"<!--\s*readme-check:(?P<options>[^>]*)-->")
FENCE = re.compile(r"^```(?P<info>\S*)\s*$")
COMMAND_TIMEOUT_S = 1800


@dataclass
class Block:
    """One checked command block: its commands in order and the exit codes it documents."""

    line: int
    commands: list[str]
    exit_code: int = 0
    no_shared_exit_code: int = 0
    runs_for_s: float | None = None


def _commands(lines: list[str]) -> list[str]:
    """Shell commands of a block: comment-only and empty lines dropped, backslash continuations joined."""
    commands, pending = [], ""
    for raw in lines:
        line = raw.rstrip()
        if pending:
            line = pending + " " + line.lstrip()
            pending = ""
        if line.endswith("\\"):
            pending = line[:-1].rstrip()
            continue
        if line.strip() and not line.lstrip().startswith("#"):
            commands.append(line.strip())
    return commands


def _options(text: str, line: int) -> tuple[int, int, float | None]:
    values = dict(item.split("=", 1) for item in text.split())
    unknown = set(values) - {"exit", "no-shared-exit", "runs-for"}
    if unknown:
        raise ValueError(f"README line {line}: unknown readme-check option {', '.join(sorted(unknown))}")
    exit_code = int(values.get("exit", 0))
    runs_for = float(values["runs-for"]) if "runs-for" in values else None
    return exit_code, int(values.get("no-shared-exit", exit_code)), runs_for


def parse_readme(text: str) -> tuple[list[Block], list[str]]:
    """The checked blocks, and one problem line per Quick start / Reproduce ``sh`` block left unchecked."""
    lines = text.splitlines()
    blocks, problems = [], []
    marker: tuple[int, int, float | None] | None = None
    section, after_reproduce = "", False
    index = 0
    while index < len(lines):
        line = lines[index]
        if line.startswith("## "):
            section, after_reproduce = line[3:].strip(), False
        if line.strip().lower().startswith("reproduce"):
            after_reproduce = True
        if found := MARKER.search(line):
            marker = _options(found.group("options"), index + 1)
        fence = FENCE.match(line)
        if fence:
            end = next((j for j in range(index + 1, len(lines)) if lines[j].startswith("```")), len(lines))
            if fence.group("info") == "sh":
                body = lines[index + 1 : end]
                if marker is not None:
                    commands = _commands(body)
                    blocks.append(Block(index + 1, commands, *marker))
                elif section == "Quick start" or after_reproduce:
                    problems.append(f"README line {index + 1}: sh block in '{section}' has no readme-check marker")
            marker = None
            after_reproduce = False
            index = end
        index += 1
    return blocks, problems


def _is_assignment(command: str) -> bool:
    name, _, value = command.partition("=")
    return bool(value) and name.isidentifier() and " " not in name


def _words(command: str, placeholders: dict[str, str]) -> list[str]:
    for name, value in placeholders.items():
        command = command.replace(f"${name}", value).replace(f"${{{name}}}", value)
    return shlex.split(command, comments=True)


def _makefile_targets() -> set[str]:
    pattern = re.compile(r"^([A-Za-z0-9_.-]+):", re.M)
    return set(pattern.findall((REPO / "Makefile").read_text()))


def static_problems(blocks: list[Block]) -> list[str]:
    """Every command of every block resolved without running it; one line per command that does not resolve."""
    sys.path.insert(0, str(REPO))
    from ncd_ros.cli import build_parser

    targets = _makefile_targets()
    problems = []
    for block in blocks:
        placeholders: dict[str, str] = {}
        for command in block.commands:
            if _is_assignment(command):
                placeholders[command.partition("=")[0]] = "/tmp/readme-check"
                continue
            words = _words(command.removesuffix("&").rstrip(), placeholders)
            where = f"README line {block.line}: {command}"
            if words[:1] == ["make"]:
                missing = [target for target in words[1:] if target not in targets]
                if missing:
                    problems.append(f"{where}: no Makefile target {', '.join(missing)}")
            elif words[:1] == [".venv/bin/ncd"]:
                try:
                    build_parser().parse_args(words[1:])
                except SystemExit as stop:
                    if stop.code:
                        problems.append(f"{where}: the ncd argument parser refuses it")
            elif words[:1] == [".venv/bin/python"] and len(words) > 1 and words[1].endswith(".py"):
                script = REPO / words[1]
                if not script.is_file():
                    problems.append(f"{where}: no script {words[1]}")
                else:
                    unknown = [w for w in words[2:] if w.startswith("--") and f'"{w.split("=")[0]}"' not in
                               script.read_text()]
                    if unknown:
                        problems.append(f"{where}: {words[1]} has no option {', '.join(unknown)}")
            elif words[:1] and words[0].removeprefix(".venv/bin/") in NODES:
                problems += [f"{where}: {problem}" for problem in _node_problems(words)]
            else:
                problems.append(f"{where}: not a make target, a .venv/bin/ncd, node or python script command")
    return problems


NODES = {"gait_phase_node": "ncd_ros/ros/gait_phase_node.py", "slip_sim_node": "ncd_ros/ros/slip_sim_node.py",
         "slip_mpc_node": "ncd_ros/ros/slip_mpc_node.py"}
"""The node executables (console scripts of setup.py) and the module that declares each one's parameters."""


def _node_problems(words: list[str]) -> list[str]:
    """A node command: a console script of the package, an existing parameter file, declared parameters."""
    name = words[0].removeprefix(".venv/bin/")
    problems = [] if f'"{name}"' in (REPO / "setup.py").read_text() else [f"{name} is not in setup.py"]
    source = (REPO / NODES[name]).read_text()
    for flag, value in zip(words, [*words[1:], ""], strict=True):
        if flag == "--params-file" and not (REPO / value).is_file():
            problems.append(f"no parameter file {value}")
        if flag == "-p" and f'"{value.split(":=")[0]}"' not in source:
            problems.append(f"{name} declares no parameter {value.split(':=')[0]}")
    return problems


@dataclass
class Outcome:
    scenario: str
    command: str
    expected: int
    status: int
    seconds: float


def _environment() -> dict[str, str]:
    """This environment without what a newcomer's shell would not have (CI flags, data folder, an active venv)."""
    environment = {key: value for key, value in os.environ.items()
                   if key not in ("CI", "NCD_WALKING_DIR", "VIRTUAL_ENV", "AMENT_PREFIX_PATH", "PYTHONPATH")}
    venv_bin = os.path.join(os.environ.get("VIRTUAL_ENV", str(REPO / ".venv")), "bin")
    environment["PATH"] = os.pathsep.join(p for p in environment.get("PATH", "").split(os.pathsep) if p != venv_bin)
    environment.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")  # node checks stay on this machine
    return environment


def block_script(block: Block, status_file: Path) -> str:
    """A bash script that runs the block's lines in order in one shell (assignments carry over, as when a reader
    pastes the block) and appends each command's exit status and duration to ``status_file``."""
    lines = ["set +e"]
    for command in block.commands:
        if _is_assignment(command):
            lines.append(command)
            continue
        lines += ["__started=$(date +%s.%N)", command,
                  f'echo "$? $__started $(date +%s.%N)" >> {shlex.quote(str(status_file))}']
    return "\n".join(lines) + "\n"


def _run_long_running(block: Block, scenario: str, clone: Path, log: Path) -> Outcome:
    """A block that starts nodes: it passes if it is still running after ``runs_for_s``; then it is interrupted
    (SIGINT to its process group, as Ctrl-C would)."""
    assert block.runs_for_s is not None
    command = " ; ".join(c for c in block.commands if not _is_assignment(c))
    started = time.perf_counter()
    with log.open("a") as stream:
        stream.write(f"\n===== {scenario}: README line {block.line} (must run {block.runs_for_s:g} s)\n")
        stream.flush()
        process = subprocess.Popen(["bash", "-c", "\n".join(block.commands)], cwd=clone, env=_environment(),
                                   stdout=stream, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                   start_new_session=True)
        try:
            status = process.wait(timeout=block.runs_for_s)
        except subprocess.TimeoutExpired:
            status = RUNNING
            os.killpg(process.pid, signal.SIGINT)
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(process.pid, signal.SIGKILL)
                process.wait()
    outcome = Outcome(scenario, command, RUNNING, status, time.perf_counter() - started)
    mark = "ok  " if status == RUNNING else "FAIL"
    result = f"still running after {block.runs_for_s:g} s" if status == RUNNING else f"exited {status}"
    print(f"  {mark} {scenario}: {result} (documented: keeps running): {command}", flush=True)
    return outcome


RUNNING = -1000
"""Outcome status of a block that was still running when its time was up (what ``runs-for`` documents)."""


def run_scenario(blocks: list[Block], with_shared: bool, source: Path, skip: list[str], log: Path) -> list[Outcome]:
    """Clone ``source`` (HEAD) into a new folder, with or without ../shared beside it, and run every block."""
    scenario = "with ../shared" if with_shared else "without ../shared"
    outcomes = []
    with tempfile.TemporaryDirectory(prefix="readme-check-") as root:
        clone = Path(root) / "ncd_ros"
        subprocess.run(["git", "clone", "--quiet", str(source), str(clone)], check=True)
        if with_shared:
            (Path(root) / "shared").symlink_to((source.parent / "shared").resolve())
        for number, block in enumerate(blocks):
            expected = block.exit_code if with_shared else block.no_shared_exit_code
            kept = replace(block, commands=[c for c in block.commands if not any(s in c for s in skip)])
            for command in set(block.commands) - set(kept.commands):
                print(f"  skipped ({scenario}): {command}", flush=True)
            commands = [c for c in kept.commands if not _is_assignment(c)]
            if block.runs_for_s is not None:
                outcomes.append(_run_long_running(kept, scenario, clone, log))
                continue
            status_file = Path(root) / f"status{number}"
            with log.open("a") as stream:
                stream.write(f"\n===== {scenario}: README line {block.line}\n")
                stream.flush()
                subprocess.run(["bash", "-c", block_script(kept, status_file)], cwd=clone, env=_environment(),
                               stdout=stream, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                               timeout=COMMAND_TIMEOUT_S * max(len(commands), 1), check=False)
            statuses = status_file.read_text().splitlines() if status_file.exists() else []
            for index, command in enumerate(commands):
                status, started, ended = (map(float, statuses[index].split()) if index < len(statuses)
                                          else (-1.0, 0.0, 0.0))
                outcome = Outcome(scenario, command, expected, int(status), ended - started)
                outcomes.append(outcome)
                mark = "ok  " if outcome.status == outcome.expected else "FAIL"
                print(f"  {mark} {scenario}: exit {outcome.status} (documented {outcome.expected}), "
                      f"{outcome.seconds:.0f} s: {command}", flush=True)
    return outcomes


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--static", action="store_true", help="only resolve the commands (no clone, no run)")
    parser.add_argument("--readme", type=Path, default=REPO / "README.md")
    parser.add_argument("--skip", action="append", default=[], metavar="TEXT",
                        help="do not run commands containing TEXT (repeatable), e.g. --skip 'make test'")
    parser.add_argument("--only", choices=("with-shared", "without-shared"), help="run one scenario only")
    parser.add_argument("--log", type=Path, default=Path(tempfile.gettempdir()) / "readme-check.log",
                        help="where the commands' output goes")
    args = parser.parse_args()
    try:
        blocks, problems = parse_readme(args.readme.read_text())
    except (OSError, ValueError) as error:
        print(f"check_readme: error: {error}", file=sys.stderr)
        return 2
    problems += static_problems(blocks)
    for problem in problems:
        print(problem, file=sys.stderr)
    commands = sum(len([c for c in b.commands if not _is_assignment(c)]) for b in blocks)
    print(f"{args.readme}: {len(blocks)} checked blocks, {commands} commands, {len(problems)} problems")
    if problems or args.static:
        return 1 if problems else 0
    args.log.write_text("")
    outcomes = []
    for with_shared in (True, False):
        if args.only and args.only != ("with-shared" if with_shared else "without-shared"):
            continue
        outcomes += run_scenario(blocks, with_shared, REPO, args.skip, args.log)
    failed = [o for o in outcomes if o.status != o.expected]
    print(f"{len(outcomes) - len(failed)} of {len(outcomes)} commands exited as documented; output in {args.log}")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
