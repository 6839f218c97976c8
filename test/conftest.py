"""Shared fixtures and helpers: the real walking recordings in ../shared/data (never copied into the repo), and
the `ncd` command line run from the source tree."""

from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
import tempfile
from collections import Counter
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
WALKING_DIR = Path(os.environ.get("NCD_WALKING_DIR", REPO.parent / "shared" / "data" / "walking"))
# The ``ncd`` console script's entry point, run from the source tree.
NCD = (sys.executable, "-m", "ncd_ros.cli")


def ncd(*args: object) -> subprocess.CompletedProcess:
    """One ``ncd`` command line, run from the repository root, its output captured."""
    return subprocess.run([*NCD, *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=300)


def ncd_here(*args: object) -> subprocess.CompletedProcess:
    """``ncd(*args)`` run by the CLI's ``main`` in this process, its output captured the same way. For commands
    refused before any work, whose run a new interpreter's two seconds of imports would be most of; what only a
    process shows (signals, the exit status of an unhandled exception, the exit flush) stays with ``ncd``. What C
    code writes to the stderr file descriptor (rcutils, a type support) is captured too, after Python's lines."""
    from ncd_ros.cli import main

    argv = list(map(str, args))
    out, err = io.StringIO(), io.StringIO()
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile("w+") as native:
        os.dup2(native.fileno(), 2)
        try:
            with contextlib.chdir(REPO), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
                try:
                    status = main(argv)
                except SystemExit as exit_:  # argparse's usage errors
                    status = exit_.code if isinstance(exit_.code, int) else 1
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        native.seek(0)
        written = native.read()
    return subprocess.CompletedProcess([*NCD, *argv], status, out.getvalue(), err.getvalue() + written)


def assert_one_line_exit_2(result: subprocess.CompletedProcess, *words: str) -> None:
    """The CLI's promise for bad input: exit status 2, one line on stderr naming ``words``, no traceback."""
    assert result.returncode == 2, result.stderr
    assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr, result.stderr
    for word in words:
        assert word in result.stderr, result.stderr


def copy_mcap(source: Path, target: Path, message=lambda data: data, **writer_options) -> None:
    """Every message of the MCAP file ``source`` written again to ``target`` by an mcap Writer with
    ``writer_options`` (no index, no chunks, another compression...), its data passed through ``message``."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with source.open("rb") as handle, target.open("wb") as out:
        writer = Writer(out, **writer_options)
        writer.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, record in make_reader(handle).iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], record.log_time, message(record.data), record.publish_time)
        writer.finish()


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    """What did not run, and why, one line per reason (a bare "128 skipped" says neither)."""
    reasons = Counter()
    for report in terminalreporter.stats.get("skipped", []):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        reasons[reason.removeprefix("Skipped: ")] += 1
    deselected = len(terminalreporter.stats.get("deselected", []))
    if not reasons and not deselected:
        return
    terminalreporter.write_sep("-", "not run, and why")
    for reason, count in reasons.most_common():
        terminalreporter.write_line(f"{count} skipped: {reason}")
    if deselected:
        selection = [f'{flag} "{value}"' for flag, value in (("-m", config.getoption("markexpr")),
                                                             ("-k", config.getoption("keyword"))) if value]
        where = (" (the benchmarks run with `make bench`, the soak tests with -m soak)"
                 if config.getoption("markexpr") else "")
        terminalreporter.write_line(f"{deselected} deselected by {' '.join(selection) or 'the selection'}{where}")


@pytest.fixture(scope="session")
def walking_dir() -> Path:
    """The dev walking CSVs; in CI their absence is a failure, elsewhere a skip."""
    if not (WALKING_DIR / "moore2015_s15_pre.csv").is_file():
        message = (f"the dev walking recordings are not in {WALKING_DIR} (../shared beside the repository; "
                   "set NCD_WALKING_DIR to their folder)")
        if os.environ.get("CI", "").lower() == "true":
            pytest.fail(message)
        pytest.skip(message)
    return WALKING_DIR


@pytest.fixture(scope="session")
def dev_recordings(walking_dir: Path):
    """The two dev recordings (pre, post) as Recordings, read once per test session."""
    from ncd_ros.data.bag_io import load_recording

    return (load_recording(walking_dir / "moore2015_s15_pre.csv"),
            load_recording(walking_dir / "moore2015_s15_post.csv"))


@pytest.fixture(scope="session")
def dev_model_path(dev_recordings, tmp_path_factory) -> Path:
    """A model trained by the default search on Protocol A's window ([5, 25) s of pre), saved once per session."""
    from ncd_ros.gait.training import GaitNCD

    path = tmp_path_factory.mktemp("models") / "pre_5_25.npz"
    GaitNCD().fit(dev_recordings[0].window(5, 20)).model_.save(path)
    return path


@pytest.fixture(scope="session")
def dev_model(dev_model_path):
    from ncd_ros.gait.model import GaitModel

    return GaitModel.load(dev_model_path)
