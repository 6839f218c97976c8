"""Interrupted writes leave the old file or nothing: never half a model, half a bag or half a CSV.

Each writer stages beside the target and renames at the end (``ncd_ros.data.atomic``, ``bag_io.write_bag``). The
writers are made to fail midway (an exception after part of the data is out) or the writing process is
SIGKILLed midway; then the target must hold exactly what it held before.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO

import ncd_ros.data.walking_csv
import ncd_ros.gait.model
from ncd_ros.data.bag_io import read_recording, write_bag, write_recording_bag
from ncd_ros.data.walking_csv import read_walking_table, write_walking_csv
from ncd_ros.gait.model import GaitModel


class DiskFull(OSError):
    pass


def leftovers(folder: Path, keep: set[str]) -> list[str]:
    return sorted(path.name for path in folder.iterdir() if path.name not in keep)


@pytest.mark.parametrize("existing", [True, False])
def test_a_model_save_that_fails_midway_keeps_the_old_model(existing, dev_model, dev_model_path, tmp_path,
                                                           monkeypatch):
    target = tmp_path / "model.npz"
    if existing:
        target.write_bytes(dev_model_path.read_bytes())
    real_savez = np.savez

    def half_then_fail(stream, **arrays):
        real_savez(stream, **dict(list(arrays.items())[:2]))
        raise DiskFull(28, "No space left on device")

    monkeypatch.setattr(ncd_ros.gait.model.np, "savez", half_then_fail)
    with pytest.raises(DiskFull):
        dev_model.save(target)
    monkeypatch.undo()
    if existing:
        assert target.read_bytes() == dev_model_path.read_bytes()
        assert GaitModel.load(target).model_id == dev_model.model_id
    assert leftovers(tmp_path, {"model.npz"}) == []
    assert target.exists() == existing


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_write_that_fails_midway_leaves_no_bag(storage, dev_recordings, tmp_path):
    joints = dev_recordings[0].joints.between(10, 12)
    complete = write_recording_bag(joints, tmp_path / "complete", storage=storage)
    messages = [(topic, message, t) for topic, message, t in _messages(complete)]

    def fails_midway():
        yield from messages[: len(messages) // 2]
        raise DiskFull(28, "No space left on device")

    with pytest.raises(DiskFull):
        write_bag(tmp_path / "half", fails_midway(), storage=storage)
    assert leftovers(tmp_path, {"complete"}) == []
    assert len(read_recording(complete).joints) == len(joints)


def _messages(bag: Path):
    from ncd_ros.data.bag_io import TYPESTORE, iter_bag_messages

    for topic, msgtype, log_time_ns, raw in iter_bag_messages(bag):
        yield topic, TYPESTORE.deserialize_cdr(raw, msgtype), log_time_ns


def test_a_csv_write_that_fails_midway_keeps_the_old_csv(walking_dir, tmp_path, monkeypatch):
    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    target = tmp_path / "out.csv"
    target.write_text("the old content\n")
    real_writer = ncd_ros.data.walking_csv.csv.writer

    class HalfWriter:
        def __init__(self, stream, **options):
            self._writer = real_writer(stream, **options)

        def writerow(self, row):
            self._writer.writerow(row)

        def writerows(self, rows):
            self._writer.writerows(rows[: len(rows) // 2])
            raise DiskFull(28, "No space left on device")

    monkeypatch.setattr(ncd_ros.data.walking_csv.csv, "writer", HalfWriter)
    with pytest.raises(DiskFull):
        write_walking_csv(table, target)
    assert target.read_text() == "the old content\n"
    assert leftovers(tmp_path, {"out.csv"}) == []


# --- SIGKILL mid-write: no exception handler runs, so only the rename protects the target ----------------------
MODEL_WRITER = """
import sys, time
import numpy as np
import ncd_ros.gait.model
from ncd_ros.gait.model import GaitModel

real_savez = np.savez
def slow_savez(stream, **arrays):
    real_savez(stream, **dict(list(arrays.items())[:2]))
    stream.flush()
    print("writing", flush=True)
    time.sleep(60)
ncd_ros.gait.model.np.savez = slow_savez
GaitModel.load(sys.argv[1]).save(sys.argv[2])
"""

BAG_WRITER = """
import sys, time
from ncd_ros.data.bag_io import _joint_messages, read_recording, write_bag

joints = read_recording(sys.argv[1]).joints
def slow():
    for number, message in enumerate(_joint_messages(joints, "/joint_states")):
        if number == len(joints) // 2:
            print("writing", flush=True)
            time.sleep(60)
        yield message
write_bag(sys.argv[2], slow(), storage=sys.argv[3])
"""


def kill_when_writing(script: str, *args: str) -> None:
    """Run ``script`` in a fresh interpreter on the source tree and SIGKILL it once it reports it is writing."""
    process = subprocess.Popen([sys.executable, "-c", textwrap.dedent(script), *args], cwd=REPO,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = process.stdout.readline()
        assert line.strip() == "writing", process.stderr.read()
        process.send_signal(signal.SIGKILL)
    finally:
        process.kill()
        process.wait(timeout=30)
    assert process.returncode == -signal.SIGKILL


def test_a_model_save_killed_midway_leaves_the_old_model_and_only_a_hidden_temporary(
        dev_model, dev_model_path, tmp_path):
    target = tmp_path / "model.npz"
    target.write_bytes(dev_model_path.read_bytes())
    kill_when_writing(MODEL_WRITER, str(dev_model_path), str(target))
    assert GaitModel.load(target).model_id == dev_model.model_id
    assert all(name.startswith(".model.npz.") for name in leftovers(tmp_path, {"model.npz"}))


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_write_killed_midway_leaves_no_bag(storage, dev_recordings, tmp_path):
    source = write_recording_bag(dev_recordings[0].joints.between(10, 12), tmp_path / "source")
    kill_when_writing(BAG_WRITER, str(source), str(tmp_path / "half"), storage)
    assert not (tmp_path / "half").exists()
    assert all(name.startswith(".half.") and name.endswith(".partial")
               for name in leftovers(tmp_path, {"source"}))


def test_an_interrupt_right_after_the_staging_folder_or_file_appears_leaves_nothing(tmp_path, monkeypatch):
    """Ctrl-C or SIGTERM the instant the temporary appears (before any byte is written) must still remove it."""
    import os

    from ncd_ros.data.atomic import atomic_output, staging_folder

    real_mkdir, real_open = Path.mkdir, os.open

    def mkdir_then_interrupt(self, *args, **kwargs):
        real_mkdir(self, *args, **kwargs)
        raise KeyboardInterrupt

    def open_then_interrupt(*args, **kwargs):
        os.close(real_open(*args, **kwargs))
        raise KeyboardInterrupt

    monkeypatch.setattr(Path, "mkdir", mkdir_then_interrupt)
    with pytest.raises(KeyboardInterrupt), staging_folder(tmp_path / "bag"):
        pass
    monkeypatch.setattr(Path, "mkdir", real_mkdir)
    monkeypatch.setattr(os, "open", open_then_interrupt)
    with pytest.raises(KeyboardInterrupt), atomic_output(tmp_path / "model.npz"):
        pass
    assert list(tmp_path.iterdir()) == []


def test_an_output_that_cannot_be_created_is_named_as_the_user_gave_it(tmp_path):
    """Not the hidden temporary beside it: the user never typed that name."""
    from ncd_ros.data.atomic import atomic_output, staging_folder

    for make in (atomic_output, staging_folder):
        target = tmp_path / "no_such_folder" / "out.npz"
        with pytest.raises(FileNotFoundError) as raised, make(target):
            pass
        assert raised.value.filename == str(target)


def test_an_output_that_cannot_replace_its_target_is_named_as_the_user_gave_it(tmp_path):
    """A folder of the output's name: the rename failed naming the hidden temporary and left nothing else."""
    from ncd_ros.data.atomic import atomic_output

    target = tmp_path / "model.npz"
    target.mkdir()
    with pytest.raises(IsADirectoryError) as raised, atomic_output(target) as tmp:
        tmp.write_bytes(b"model")
    assert raised.value.filename == str(target)
    assert [path.name for path in tmp_path.iterdir()] == ["model.npz"] and target.is_dir()


@pytest.mark.parametrize("command", [["slip", "train", "--seconds", "6", "-o"],
                                     ["slip", "control", "--model", "m.npz", "--seconds", "1", "--plot"],
                                     ["train", "{csv}", "-o"], ["evaluate", "{csv}", "--model", "{model}", "--plot"],
                                     ["evaluate", "{csv}", "--model", "{model}", "--events-csv"]])
@pytest.mark.parametrize("ending", ["/", "/."])
def test_an_output_name_ending_in_a_slash_is_refused_not_written_under_another_name(
        command, ending, dev_model_path, walking_dir, tmp_path, capsys):
    """`--plot x.png/` names a folder x.png; the slash was dropped and a file x.png written."""
    from ncd_ros.cli import main

    inputs = {"csv": str(walking_dir / "moore2015_s15_pre.csv"), "model": str(dev_model_path)}
    assert main([*(word.format(**inputs) for word in command), f"{tmp_path / 'out.npz'}{ending}"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "names a folder (it ends in /, /. or /..)" in error
    assert list(tmp_path.iterdir()) == []


def test_a_command_refuses_a_folder_as_its_output_file_before_any_work(tmp_path, capsys):
    """`--force` does not make a folder a file: refused up front, naming the folder, exit status 2."""
    from ncd_ros.cli import main

    (tmp_path / "out").mkdir()
    assert main(["slip", "train", "--seconds", "6", "-o", str(tmp_path / "out"), "--force"]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and f"{tmp_path / 'out'}: is a folder" in error
