"""Property-based fuzzing of every offline input boundary: the CSV importer, the bag reader, the model loader,
the streaming estimator's sample handler and the ``ncd`` argument paths.

Each must end in a result or a typed :class:`~ncd_ros.errors.NcdError` (for the CLI: exit 0, or exit 2 with
one line on stderr), never another exception, a hang or a traceback. Example counts are kept modest so the
default run stays fast; ``FUZZ_SCALE=10 pytest test/test_fuzz_inputs.py`` runs ten times as many.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import shutil
import zipfile
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from conftest import copy_mcap
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ncd_ros.cli import main
from ncd_ros.data.bag_io import (
    JointState,
    import_walking_csv,
    make_header,
    read_recording,
    write_bag,
    write_recording_bag,
)
from ncd_ros.data.model_file import checksum as _checksum
from ncd_ros.data.recording import JointSeries
from ncd_ros.data.walking_csv import read_walking_csv
from ncd_ros.errors import InputDataError, ModelFileError
from ncd_ros.gait.estimator import UNKNOWN_MODE, InvalidSample, StreamingEstimator
from ncd_ros.gait.model import GaitModel
from ncd_ros.vocabulary import JOINT_NAMES, seconds_to_ns

SCALE = int(os.environ.get("FUZZ_SCALE", "1"))


def fuzz(examples: int):
    """Hypothesis settings for one boundary: ``examples`` cases (times FUZZ_SCALE), no deadline (shared CI)."""
    return settings(max_examples=examples * SCALE, deadline=None, derandomize=True, database=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.fixture(scope="module")
def csv_lines(walking_dir) -> list[str]:
    """The header and the first 60 rows of a real walking CSV, the seed the mutations start from."""
    with (walking_dir / "moore2015_s15_pre.csv").open() as handle:
        return [next(handle) for _ in range(61)]


def assert_sane(joints: JointSeries) -> None:
    """What every reader promises about a recording it returns."""
    assert len(joints) >= 1 and np.all(np.diff(joints.stamps) > 0)
    assert joints.positions.shape == (len(joints), len(JOINT_NAMES)) and np.isfinite(joints.positions).all()


# --- CSV importer ---------------------------------------------------------------------------------------------
COLUMNS = ("time", *JOINT_NAMES, "left_grf", "right_grf", "left_contact", "right_contact", "left_hip_vel", "extra")
CELLS = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.integers(-3, 3).map(str),
                  st.sampled_from(["", " ", "nan", "1e400", "0x10", "1_0", "--1", "\x00", '"', "1,2"]),
                  st.text(max_size=6))


@st.composite
def mutated_csv(draw, lines: list[str]) -> bytes:
    """A real CSV with a few edits: cells replaced, lines dropped, swapped or duplicated, cut, bytes inserted."""
    rows = [line.rstrip("\n").split(",") for line in lines[: draw(st.integers(1, len(lines)))]]
    for _ in range(draw(st.integers(1, 4))):
        edit = draw(st.sampled_from(["cell", "drop", "swap", "duplicate", "header"]))
        row = draw(st.integers(0, len(rows) - 1))
        if edit == "cell" and rows[row]:
            rows[row][draw(st.integers(0, len(rows[row]) - 1))] = draw(CELLS)
        elif edit == "drop" and len(rows) > 1:
            del rows[row]
        elif edit == "swap":
            other = draw(st.integers(0, len(rows) - 1))
            rows[row], rows[other] = rows[other], rows[row]
        elif edit == "duplicate":
            rows.insert(row, list(rows[row]))
        else:
            rows[0] = draw(st.lists(st.sampled_from(COLUMNS), max_size=9))
    data = "\n".join(",".join(row) for row in rows).encode()
    cut = draw(st.integers(0, len(data)))
    return data[:cut] + draw(st.binary(max_size=3)) + data[cut:] if draw(st.booleans()) else data[:cut]


@fuzz(200)
@given(data=st.data())
def test_csv_importer_returns_a_sane_recording_or_an_input_data_error(data, csv_lines, scratch):
    path = scratch / "fuzzed.csv"
    path.write_bytes(data.draw(st.one_of(mutated_csv(csv_lines), st.binary(max_size=200))))
    try:
        recording = read_walking_csv(path)
    except InputDataError as error:
        assert str(path) in str(error)  # the message names the file
        return
    assert_sane(recording.joints)


@st.composite
def finite_tables(draw) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times (strictly increasing, >= 0), joint angles and forces of a small valid table."""
    n = draw(st.integers(1, 40))
    steps = draw(st.lists(st.floats(1e-4, 0.05), min_size=n, max_size=n))
    start = draw(st.floats(0, 1e6))
    times = start + np.cumsum(steps)
    values = st.floats(-1e6, 1e6, allow_nan=False)
    positions = np.array(draw(st.lists(st.lists(values, min_size=4, max_size=4), min_size=n, max_size=n)))
    force = np.array(draw(st.lists(st.floats(-10, 2000), min_size=n, max_size=n)))
    return times, positions, force


@fuzz(25)
@given(table=finite_tables(), storage=st.sampled_from(["mcap", "sqlite3"]))
def test_a_valid_csv_survives_the_round_trip_to_a_bag(table, storage, scratch):
    times, positions, force = table
    csv_path, bag = scratch / "valid.csv", scratch / "valid_bag"
    shutil.rmtree(bag, ignore_errors=True)
    rows = np.column_stack([times, positions, force, force[::-1]])
    np.savetxt(csv_path, rows, delimiter=",", fmt="%.17g", comments="",
               header="time,left_hip,left_knee,right_hip,right_knee,left_grf,right_grf")
    import_walking_csv(csv_path, bag, storage=storage)
    joints = read_recording(bag).joints
    assert_sane(joints)
    np.testing.assert_allclose(joints.stamps, times, atol=1e-9)
    np.testing.assert_array_equal(joints.positions, positions)


# --- bag reader ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bag_files(dev_recordings, scratch) -> dict[str, Path]:
    """The storage file of a 1 s real bag (joints and foot forces) in each storage format."""
    joints = dev_recordings[0].joints.between(10, 11)
    force = {side: (joints.stamps, np.full(len(joints), 400.0)) for side in ("left", "right")}
    files = {}
    for storage, suffix in (("mcap", ".mcap"), ("sqlite3", ".db3")):
        bag = write_recording_bag(joints, scratch / f"seed_{storage}", force=force, storage=storage)
        files[suffix] = next(bag.glob(f"*{suffix}"))
    return files


@st.composite
def damaged(draw, data: bytes) -> bytes:
    """``data`` with bytes overwritten, cut off or inserted: what a bad disk, a copy or a crash leaves."""
    data = bytearray(data)
    kind = draw(st.sampled_from(["overwrite", "truncate", "insert"]))
    if kind == "truncate":
        return bytes(data[: draw(st.integers(0, len(data) - 1))])
    for _ in range(draw(st.integers(1, 8))):
        at = draw(st.integers(0, len(data) - 1))
        if kind == "overwrite":
            data[at] = draw(st.integers(0, 255))
        else:
            data[at:at] = draw(st.binary(min_size=1, max_size=16))
    return bytes(data)


def assert_reads_or_names_itself(path: Path) -> None:
    """A damaged bag either reads into sane joints or fails with an InputDataError that names the file."""
    try:
        recording = read_recording(path)
    except InputDataError as error:
        assert str(path) in str(error)
        return
    assert_sane(recording.joints)


@fuzz(150)
@given(data=st.data(), suffix=st.sampled_from([".mcap", ".mcap", ".db3"]))
def test_a_damaged_bag_reads_or_fails_with_an_input_data_error(data, suffix, bag_files, scratch):
    path = scratch / f"damaged{suffix}"
    path.write_bytes(data.draw(damaged(bag_files[suffix].read_bytes())))
    assert_reads_or_names_itself(path)


@fuzz(100)
@given(data=st.data())
def test_recovering_a_damaged_mcap_gives_a_readable_file_or_an_input_data_error(data, bag_files, scratch):
    """`ncd recover-bag` on whatever a bad disk, a copy or a crash leaves: a file the readers take, or one clear
    error (and then no output)."""
    from ncd_ros.data.mcap_recovery import recover_mcap

    path, target = scratch / "damaged_for_recovery.mcap", scratch / "recovered.mcap"
    path.write_bytes(data.draw(damaged(bag_files[".mcap"].read_bytes())))
    target.unlink(missing_ok=True)
    try:
        kept = recover_mcap(path, target)
    except InputDataError as error:
        assert str(path) in str(error) and not target.exists()
        return
    assert kept.messages == sum(kept.topics.values()) > 0
    assert_reads_or_names_itself(target)


SQLITE_VALUES = st.one_of(st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=False), st.text(max_size=8),
                          st.binary(max_size=64))


@fuzz(60)
@given(changes=st.lists(st.tuples(st.integers(1, 300), st.sampled_from(["timestamp", "data"]), SQLITE_VALUES),
                        min_size=1, max_size=4))
def test_a_sqlite3_bag_with_odd_column_types_reads_or_fails_with_an_input_data_error(changes, bag_files, scratch):
    """Rows whose timestamp or data hold another SQLite type (text, real, integer, a foreign blob)."""
    import sqlite3

    path = scratch / "odd_types.db3"
    path.write_bytes(bag_files[".db3"].read_bytes())
    with sqlite3.connect(path) as connection:
        for row, column, value in changes:
            connection.execute(f"UPDATE messages SET {column} = ? WHERE id = ?", (value, row))
    connection.close()
    assert_reads_or_names_itself(path)


NAME_LISTS = st.one_of(st.permutations(JOINT_NAMES).map(list), st.lists(st.sampled_from([*JOINT_NAMES, "ankle"]),
                                                                        max_size=6))
VALUES = st.floats(allow_nan=True, allow_infinity=True)


@st.composite
def joint_messages(draw) -> list:
    """JointState messages with free names, lengths, values and stamps (repeated, zero, backwards)."""
    messages = []
    stamp = draw(st.floats(0, 100))
    for _ in range(draw(st.integers(1, 12))):
        stamp = max(0.0, stamp + draw(st.sampled_from([0.01, 0.01, 0.01, 0.0, -0.02, 1.0])))
        names = draw(NAME_LISTS)
        size = len(names) + draw(st.sampled_from([0, 0, 0, -1, 1]))
        positions = draw(st.lists(st.one_of(st.floats(-3, 3), VALUES), min_size=max(size, 0), max_size=max(size, 0)))
        velocities = draw(st.sampled_from([[], positions]))
        messages.append(("/joint_states", JointState(
            header=make_header(stamp), name=names, position=np.array(positions, dtype=np.float64),
            velocity=np.array(velocities, dtype=np.float64), effort=np.zeros(0)), seconds_to_ns(stamp)))
    return messages


@fuzz(60)
@given(messages=joint_messages())
def test_any_joint_state_content_reads_or_fails_with_an_input_data_error(messages, scratch):
    bag = scratch / "messages"
    shutil.rmtree(bag, ignore_errors=True)
    write_bag(bag, messages)
    try:
        recording = read_recording(bag)
    except InputDataError as error:
        assert str(bag) in str(error)
        return
    assert_sane(recording.joints)


# --- model loader ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def model_bytes(dev_model_path) -> bytes:
    return dev_model_path.read_bytes()


@pytest.fixture(scope="module")
def model_parts(dev_model_path) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(dev_model_path, allow_pickle=False) as archive:
        contents = {name: archive[name] for name in archive.files}
    header = json.loads(contents.pop("header").tobytes())
    contents.pop("checksum")
    return header, contents


def assert_usable(model: GaitModel, stream: JointSeries) -> None:
    """A model that loads must run: every output a mode id of the model or 255."""
    estimator = StreamingEstimator(model)
    n = len(model.joint_names)
    for stamp, row in zip(stream.stamps, stream.positions, strict=True):
        mode = estimator.update(stamp, row[:n] if n <= row.size else np.resize(row, n)).mode
        assert mode == UNKNOWN_MODE or 0 <= mode < model.n_modes


@pytest.fixture(scope="module")
def stream(dev_recordings) -> JointSeries:
    return dev_recordings[1].joints.between(12, 12.3)


@fuzz(120)
@given(data=st.data())
def test_a_damaged_model_file_loads_or_fails_with_a_model_file_error(data, model_bytes, stream, scratch):
    path = scratch / "damaged.npz"
    path.write_bytes(data.draw(damaged(model_bytes)))
    try:
        model = GaitModel.load(path)
    except ModelFileError as error:
        assert str(path) in str(error)
        return
    assert_usable(model, stream)


JSON_VALUES = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(-3, 300), st.floats(allow_nan=True, allow_infinity=True),
              st.text(max_size=8), st.sampled_from(["constant+linear", "trig:x", "estimated", "measured"])),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=3),
    max_leaves=8)


def leaf_paths(value, prefix=()) -> list[tuple]:
    """Every place in a JSON document a fuzzer can overwrite (the containers themselves too)."""
    paths = [prefix] if prefix else []
    children = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, child in children:
        paths.extend(leaf_paths(child, (*prefix, key)))
    return paths


def crafted_model(path: Path, header: dict, arrays: dict[str, np.ndarray]) -> None:
    """A model file with a valid checksum: the checksum is no secret, so validation must not rest on it."""
    header_bytes = json.dumps(header).encode()
    np.savez(path, header=np.frombuffer(header_bytes, dtype=np.uint8),
             checksum=np.frombuffer(_checksum(header_bytes, arrays).encode(), dtype=np.uint8), **arrays)


@fuzz(150)
@given(data=st.data())
def test_a_crafted_model_with_a_valid_checksum_is_usable_or_refused(data, model_parts, stream, scratch):
    header, arrays = json.loads(json.dumps(model_parts[0])), dict(model_parts[1])
    if data.draw(st.booleans(), label="edit the header"):
        where = data.draw(st.sampled_from([p for p in leaf_paths(header) if p[0] != "training"]), label="field")
        target = header
        for key in where[:-1]:
            target = target[key]
        target[where[-1]] = data.draw(JSON_VALUES, label="value")
    else:
        name = data.draw(st.sampled_from(sorted(arrays)), label="array")
        dtype = data.draw(st.sampled_from([np.float64, np.float32, np.int64, np.complex128, np.bool_]))
        shape = data.draw(st.sampled_from([arrays[name].shape, (), (0,), (3,), (2, 2), arrays[name].shape[::-1]]))
        fill = data.draw(st.sampled_from([0.0, 1.0, -1.0, math.nan, math.inf, 1e300]))
        arrays[name] = np.full(shape, fill).astype(dtype) if dtype is not np.bool_ else np.full(shape, fill != 0)
    path = scratch / "crafted.npz"
    crafted_model(path, header, arrays)
    try:
        model = GaitModel.load(path)
    except ModelFileError as error:
        assert str(path) in str(error)
        return
    assert_usable(model, stream)


# Sizes a header can claim: each far beyond a gait model, some enough to exhaust memory if built before checked.
HUGE_VALUES = st.sampled_from([10**9, 10**18, 2**63, 1e300, 1e-300, -1e300, 65_536, 4096, 1000, 256])
ODD_DTYPES = st.sampled_from(["<U4", "|S4", "<c16", "|V8", "<M8[s]", "<m8[s]", ">f8", "<f2", "<i8", "|b1",
                              [("a", "<f8"), ("b", "<i4")]])


def sized_header_edit(draw, header: dict) -> None:
    """A field that sets a size (taps, modes, joints, lift degree on many joints) or a rate/duration, made huge."""
    choice = draw(st.sampled_from(["velocity_taps", "min_dwell_s", "sample_rate_hz", "n_modes", "joints",
                                   "lift", "nesting", "offset"]))
    value = draw(HUGE_VALUES)
    if choice in ("velocity_taps", "min_dwell_s", "sample_rate_hz"):
        header[choice] = value
    elif choice == "n_modes":
        header["channels"][0]["n_modes"] = value
    elif choice == "offset" and header["transitions"]:
        header["transitions"][0]["offset_s"] = value
    elif choice in ("joints", "lift"):
        count = draw(st.sampled_from([32, 64, 65, 500, 1000]))
        header["joint_names"] = [f"j{i}" for i in range(count)]
        header["channels"] = [{"name": "all", "joint_indices": list(range(count)), "n_modes": 2,
                               "basis": draw(st.sampled_from(["constant+linear+cubic", "quadratic", "trig:3"])),
                               "n_features": draw(HUGE_VALUES)}]
        header["transitions"] = []
    else:
        header["training"] = f"NESTED{draw(st.sampled_from([100, 10_000, 200_000]))}"


@st.composite
def odd_archives(draw, header: dict, arrays: dict[str, np.ndarray]) -> bytes:
    """A model archive with valid checksums where one can be computed, and one odd thing: a member of an odd
    type (text, bytes, complex, void, datetime, structured, big-endian), a member that is not ``.npy``, a
    header stored as text or numbers, or a header field claiming a huge size."""
    header, arrays = json.loads(json.dumps(header)), dict(arrays)
    kind = draw(st.sampled_from(["odd member", "not npy", "header type", "huge field"]))
    members: dict[str, bytes] = {}
    if kind == "huge field":
        sized_header_edit(draw, header)
    header_bytes = json.dumps(header).encode()
    nested = re.search(rb'"NESTED(\d+)"', header_bytes)
    if nested:  # a training record nested that deep
        depth = int(nested.group(1))
        header_bytes = header_bytes.replace(nested.group(0), b"[" * depth + b"]" * depth)
    header_array = np.frombuffer(header_bytes, dtype=np.uint8)
    if kind == "header type":
        header_array = draw(st.sampled_from([np.array(header_bytes.decode()), header_array.astype(np.int64),
                                             header_array.reshape(1, -1), np.array(header_bytes)]))
    if kind == "odd member":
        name = draw(st.sampled_from([*sorted(arrays), "extra"]))
        shape = arrays[name].shape if name in arrays else (3,)
        arrays[name] = np.zeros(shape, dtype=np.dtype(draw(ODD_DTYPES)))
    try:
        digest = _checksum(header_bytes, arrays)
    except (TypeError, ValueError):  # no float64 view of the odd member: any checksum will do
        digest = "0" * 64
    for name, array in {"header": header_array, "checksum": np.frombuffer(digest.encode(), np.uint8),
                        **arrays}.items():
        buffer = io.BytesIO()
        np.save(buffer, array, allow_pickle=False)
        members[f"{name}.npy"] = buffer.getvalue()
    if kind == "not npy":
        name = draw(st.sampled_from(sorted(members)))
        members[draw(st.sampled_from([name.removesuffix(".npy"), name + ".txt", "dir/"]))] = members.pop(name)
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return buffer.getvalue()


@fuzz(120)
@given(data=st.data())
def test_an_odd_archive_with_valid_checksums_is_usable_or_one_model_file_error(data, model_parts, stream, scratch):
    """What found the loader's crashes (ValueError/TypeError from odd members, RecursionError from nesting,
    AttributeError from a header that is not .npy) and its 17 GB allocation (a huge lift from a small file)."""
    path = scratch / "odd.npz"
    path.write_bytes(data.draw(odd_archives(*model_parts)))
    try:
        model = GaitModel.load(path)
    except ModelFileError as error:
        assert str(path) in str(error) and "\n" not in str(error)
        return
    assert_usable(model, stream)


# --- the estimator's sample handler ---------------------------------------------------------------------------
SAMPLE_KINDS = ("ok", "ok", "ok", "ok", "repeat_stamp", "backwards", "gap", "nan", "inf", "huge", "short", "long",
                "nan_velocity", "short_velocity")
REASONS = {"wrong_length", "non_finite", "out_of_range", "stamp_not_increasing"}


@fuzz(80)
@given(kinds=st.lists(st.sampled_from(SAMPLE_KINDS), min_size=1, max_size=60), measured=st.booleans())
def test_rejected_samples_leave_the_estimator_as_if_they_had_never_come(kinds, measured, dev_model, stream):
    """Every sample gives a valid mode or an InvalidSample; the rejected ones change nothing after them."""
    model = replace(dev_model, velocity_source="measured" if measured else "estimated")
    fuzzed, clean = StreamingEstimator(model), StreamingEstimator(model)
    stamp = 0.0
    for index, kind in enumerate(kinds):
        row = stream.positions[index % len(stream)]
        step = {"repeat_stamp": 0.0, "backwards": -0.005, "gap": 0.5}.get(kind, 0.01)
        positions = {"nan": np.where(np.arange(4) == 1, math.nan, row), "inf": np.full(4, -math.inf),
                     "huge": row * 1e300, "short": row[:3], "long": np.append(row, 0.0)}.get(kind, row)
        velocities = {"nan_velocity": np.full(4, math.nan), "short_velocity": np.zeros(2)}.get(kind, row * 0.1)
        try:
            output = fuzzed.update(stamp + step, positions, velocities)
        except InvalidSample as rejected:
            assert rejected.reason in REASONS
            continue
        stamp += step
        assert output.mode == UNKNOWN_MODE or 0 <= output.mode < model.n_modes
        assert output == clean.update(stamp, positions, velocities)


# --- the command line ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def cli_files(scratch, walking_dir, dev_model_path, csv_lines) -> dict[str, str]:
    """Paths the fuzzer picks from: real and broken inputs, and outputs that do not exist yet."""
    folder = scratch / "cli"
    folder.mkdir()
    (folder / "short.csv").write_text("".join(csv_lines))
    (folder / "garbage.npz").write_bytes(b"PK\x03\x04 not really")
    (folder / "empty.csv").write_text("")
    import_walking_csv(folder / "short.csv", folder / "short_bag")
    return {"csv": str(folder / "short.csv"), "bag": str(folder / "short_bag"), "model": str(dev_model_path),
            "garbage": str(folder / "garbage.npz"), "empty": str(folder / "empty.csv"), "folder": str(folder),
            "missing": str(folder / "missing" / "x.csv"), "new": str(folder / "new_output")}


ARGUMENT_VALUES = ("nan", "inf", "-1", "0", "1e308", "abc", "", "-", "--", "0.5", "3")
COMMANDS = {  # the offline commands, each with the options it takes; the ROS and hour-long ones are left out
    "import-csv": ["--storage"], "info": ["--json"], "synth-walk": ["--seconds", "--rate", "--seed", "--preset"],
    "evaluate": ["--model", "--start", "--end", "--tolerance-ms", "--json", "--cold-start", "--joint-names",
                 "--joint-topic"],
    "train": ["-o", "--start", "--duration", "--preset", "--joint-names", "--joint-topic", "--config"],
}


@st.composite
def command_lines(draw, files: dict[str, str]) -> list[str]:
    command = draw(st.sampled_from(sorted(COMMANDS)))
    printable = st.text(st.characters(blacklist_categories=("Cc", "Cs", "Zl", "Zp")), max_size=5)  # no line breaks
    token = st.one_of(st.sampled_from(sorted(files.values())), st.sampled_from(ARGUMENT_VALUES), printable)
    argv = [command, *draw(st.lists(token, max_size=3))]
    for option in draw(st.lists(st.sampled_from(COMMANDS[command]), max_size=4)):
        argv += [option, *draw(st.lists(token, max_size=2))]
    return argv


@fuzz(120)
@given(data=st.data())
def test_every_command_line_exits_0_or_2_with_one_line_and_no_traceback(data, cli_files, monkeypatch):
    monkeypatch.chdir(cli_files["folder"])  # a relative output name ("nan", "abc") lands there, not in the repo
    argv = data.draw(command_lines(cli_files))
    if argv[0] == "train":
        argv += ["--duration", "1", "--quiet"]  # the last --duration wins: training stays short
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(argv)
        except SystemExit as exit_:  # argparse: --help, or an argument error
            code = exit_.code
    shutil.rmtree(cli_files["new"], ignore_errors=True)
    Path(cli_files["new"]).unlink(missing_ok=True)
    assert code in (0, 2), (argv, code, stderr.getvalue())
    assert "Traceback" not in stderr.getvalue()
    if code == 2:
        lines = stderr.getvalue().strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("ncd") and "error" in lines[0], (argv, lines)


# --- regressions: each defect the fuzzing found, as a plain test ------------------------------------------------
def test_bag_with_nan_position_is_refused_naming_topic_joint_and_time(scratch):
    bag = scratch / "nan_bag"
    write_bag(bag, [("/joint_states", JointState(header=make_header(0.01 * i), name=list(JOINT_NAMES),
                                                 position=np.array([0.1, math.nan if i == 3 else 0.2, 0.3, 0.4]),
                                                 velocity=np.zeros(0), effort=np.zeros(0)), seconds_to_ns(0.01 * i))
                    for i in range(5)])
    with pytest.raises(InputDataError, match=r"/joint_states: position of left_knee is nan at t=0\.030000 s"):
        read_recording(bag)


@pytest.mark.parametrize("first_time", ["-1.0", "3e9"])
def test_csv_with_times_a_bag_cannot_hold_is_refused_and_nothing_is_written(first_time, scratch):
    csv_path, bag = scratch / f"times_{first_time}.csv", scratch / f"times_{first_time}_bag"
    csv_path.write_text(f"time,left_hip,left_knee,right_hip,right_knee\n{first_time},0,0,0,0\n4e9,0,0,0,0\n")
    with pytest.raises(InputDataError, match="do not fit a bag"):
        import_walking_csv(csv_path, bag)
    assert not bag.exists() and not list(scratch.glob(f".{bag.name}.*"))


def test_bag_with_a_garbage_record_length_is_an_input_data_error(bag_files, scratch):
    """A flipped byte in an MCAP record length made rosbags ask for exabytes (MemoryError / OverflowError)."""
    data = bytearray(bag_files[".mcap"].read_bytes())
    footer = len(data) - 8 - 29  # the footer record (opcode, length, summary start, offset start, crc), then magic
    summary_start = int.from_bytes(data[footer + 9: footer + 17], "little")
    data[summary_start + 1: summary_start + 9] = (2**62).to_bytes(8, "little")  # the first summary record's length
    path = scratch / "huge_length.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(InputDataError, match=re.escape(str(path))):
        read_recording(path)


def test_a_clock_reset_restarts_the_estimator_but_a_stray_stamp_back_is_only_rejected(dev_model, dev_recordings):
    """Stamps that went back for good once gave 255 until the old time came back (30 s back: 30 s of 255). After
    the new time base the estimator goes on as after a gap: filters restarted, the tracked offsets kept."""
    joints = dev_recordings[1].window(20, 4).joints
    at = len(joints) // 2
    stamps = joints.stamps.copy()
    stamps[at:] -= 30.0
    estimator, gapped = StreamingEstimator(dev_model), StreamingEstimator(dev_model)
    outputs, drift = [], []
    for stamp, row in zip(stamps, joints.positions, strict=True):
        try:
            outputs.append(estimator.update(stamp, row))
        except InvalidSample as rejected:
            assert rejected.reason == "stamp_not_increasing"
            outputs.append(None)
        drift.append(estimator.offset_drift)
    rejected = [i for i, output in enumerate(outputs) if output is None]
    restart = rejected[-1] + 1
    assert rejected == list(range(at, restart))  # the samples until the run back has lasted max_gap_s
    assert stamps[restart - 1] - stamps[at] <= estimator.max_gap_s < stamps[restart] - stamps[at]
    assert outputs[restart].reset
    assert drift[restart] == drift[at - 1] and max(map(abs, drift[restart])) > 0  # kept (the jump is not learned)
    for stamp, row in zip(stamps[:at] - 31.0, joints.positions[:at], strict=True):  # the same, then a gap
        gapped.update(stamp, row)
    expected = [gapped.update(stamp, row) for stamp, row in zip(stamps[restart:], joints.positions[restart:],
                                                                strict=True)]
    assert expected[0].reset
    assert [o.mode for o in outputs[restart:]] == [o.mode for o in expected]


def test_a_bag_cut_after_its_magic_bytes_is_an_input_data_error(bag_files, scratch):
    """rosbags raised TypeError (``ord()`` of an empty read) on an MCAP file that ends after its magic."""
    path = scratch / "magic_only.mcap"
    path.write_bytes(bag_files[".mcap"].read_bytes()[:8])
    with pytest.raises(InputDataError, match=r"magic_only\.mcap ends before its footer .*ncd recover-bag"):
        read_recording(path)


def test_a_sqlite3_bag_with_any_block_overwritten_reads_or_is_an_input_data_error(bag_files, scratch):
    """rosbags reads .db3 with apsw, whose CorruptError ("database disk image is malformed") escaped for
    several of these blocks (data pages read while iterating messages)."""
    data = bag_files[".db3"].read_bytes()
    path = scratch / "overwritten.db3"
    for start in range(0, len(data), 128):
        path.write_bytes(data[:start] + b"\xff" * 128 + data[start + 128:])
        try:
            assert_sane(read_recording(path).joints)
        except InputDataError as error:
            assert str(path) in str(error)


@pytest.mark.parametrize("option", [["--seconds", "1e308"], ["--rate", "inf"], ["--seed", "-1"]])
def test_synth_walk_refuses_sizes_it_cannot_hold_with_one_line(option, scratch, capsys):
    try:
        code = main(["synth-walk", str(scratch / "never"), *option])
    except SystemExit as exit_:  # refused by the argument type, at parse time
        code = exit_.code
    assert code == 2
    assert capsys.readouterr().err.count("\n") == 1
    assert not (scratch / "never").exists()


@pytest.mark.parametrize("command", ["train", "evaluate"])
def test_an_empty_joint_topic_is_refused_not_taken_for_the_default(command, scratch, capsys):
    """`--joint-topic ''` read /joint_states without a word."""
    with pytest.raises(SystemExit) as exit_:
        main([command, str(scratch / "walk.csv"), "-o" if command == "train" else "--model", str(scratch / "m.npz"),
              "--joint-topic", ""])
    assert exit_.value.code == 2
    assert "argument --joint-topic: must be a topic name, not ''" in capsys.readouterr().err


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
@pytest.mark.parametrize("indexed", [True, False])
@pytest.mark.filterwarnings("ignore::ncd_ros.data.bag_stream.SequentialReadWarning")  # expected without an index
def test_a_damaged_compressed_mcap_chunk_is_an_input_data_error(compression, indexed, bag_files, scratch):
    """zstandard's ZstdError and lz4's RuntimeError escaped from a chunk whose compressed bytes were damaged,
    both where the chunk index is read and where rosbags reads the file from the start."""
    from mcap.writer import CompressionType, IndexType

    path = scratch / f"compressed_{compression}_{indexed}.mcap"
    copy_mcap(bag_files[".mcap"], path, compression=CompressionType[compression.upper()],
              index_types=IndexType.ALL if indexed else IndexType.NONE)
    assert_sane(read_recording(path).joints)
    data = bytearray(path.read_bytes())
    position = 8  # the records after the magic: the header, then the chunk
    while data[position] != 0x06:
        position += 9 + int.from_bytes(data[position + 1: position + 9], "little")
    records = position + 9 + 28 + 4 + len(compression) + 8  # after the times, sizes, crc and compression name
    data[records: records + 8] = bytes(byte ^ 0xFF for byte in data[records: records + 8])  # the frame header
    path.write_bytes(bytes(data))
    with pytest.raises(InputDataError, match=re.escape(f"{path}: damaged bag")):
        read_recording(path)


def test_a_chunk_that_says_it_unpacks_to_a_terabyte_is_refused_before_anything_is_allocated(
        bag_files, scratch, monkeypatch):
    """A zstd frame without its content size, in a chunk whose index said 1 TB: zstandard asked for the terabyte,
    and the read ended in "damaged bag (MemoryError)" (the same call alone took 230 s and 1000 s to fail)."""
    import zstandard

    monkeypatch.setattr(zstandard, "compress", zstandard.ZstdCompressor(write_content_size=False).compress)
    path = craft_chunk_sizes(bag_files[".mcap"], scratch / "terabyte.mcap", "ZSTD", lambda size: 2**40)
    with pytest.raises(InputDataError, match=r"says it unpacks to 1099511627776 bytes, more than the 1073741824"):
        read_recording(path)


def test_a_zstd_frame_that_states_more_than_its_index_is_refused_before_it_is_unpacked(bag_files, scratch):
    """zstandard unpacks a frame to the size its header states, whatever bound it is given: a 677 kB bag whose
    frames held 1.6 GB reached 1.6 GB of memory before its size was found to differ from the index's."""
    path = craft_chunk_sizes(bag_files[".mcap"], scratch / "zstd_states_more.mcap", "ZSTD", lambda size: size - 1)
    with pytest.raises(InputDataError, match=r"zstd chunk at byte \d+ says it unpacks to (\d+) bytes, more than the "
                                             r"\d+ bytes its index says"):
        read_recording(path)


def test_an_lz4_chunk_is_unpacked_no_further_than_its_index_says(bag_files, scratch):
    """lz4 unpacked the whole frame whatever the index said (an lz4 frame holds up to 255 times its size)."""
    path = craft_chunk_sizes(bag_files[".mcap"], scratch / "lz4.mcap", "LZ4", lambda size: size - 1)
    with pytest.raises(InputDataError, match=r"lz4 chunk at byte \d+ unpacks to more than the \d+ bytes its index"):
        read_recording(path)


def craft_chunk_sizes(source: Path, path: Path, compression: str, size: Callable[[int], int]) -> Path:
    """``source`` rewritten with chunks compressed so, each ChunkIndex record (opcode 0x08) then saying the chunk
    unpacks to ``size(its size)``."""
    from mcap.writer import CompressionType

    copy_mcap(source, path, compression=CompressionType[compression])
    data = bytearray(path.read_bytes())
    position, crafted = 8, 0
    while position + 9 <= len(data) and data[position] != 0x02:  # up to the footer
        opcode, length = data[position], int.from_bytes(data[position + 1: position + 9], "little")
        if opcode == 0x08:
            field = position + 9 + 32  # after the start and end times, the chunk's offset and length
            field += 4 + int.from_bytes(data[field: field + 4], "little") + 8  # message index offsets, their length
            field += 4 + int.from_bytes(data[field: field + 4], "little") + 8  # compression name, compressed size
            data[field: field + 8] = size(int.from_bytes(data[field: field + 8], "little")).to_bytes(8, "little")
            crafted += 1
        position += 9 + length
    assert crafted
    path.write_bytes(bytes(data))
    return path


def test_a_damaged_npy_header_is_a_model_file_error(model_bytes, scratch):
    """numpy parses a .npy header that is no Python literal a second time, with tokenize, whose TokenError (an
    unclosed bracket) escaped; the fuzzer found it."""
    with zipfile.ZipFile(io.BytesIO(model_bytes)) as archive:
        members = {info.filename: archive.read(info) for info in archive.infolist()}
    header = members["header.npy"]
    members["header.npy"] = header.replace(b"), }", b",\x00 }", 1)  # a NUL byte, and the shape's "(" left open
    path = scratch / "npy_header.npz"
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    with pytest.raises(ModelFileError, match=re.escape(f"{path}: not a readable ncd_ros model file")):
        GaitModel.load(path)


def test_a_benchmark_skips_a_recording_not_in_seconds_with_the_reason(walking_dir, scratch):
    """Time in milliseconds stopped the whole benchmark ("no contact truth in the training window")."""
    from ncd_ros.evaluation.benchmark import run_benchmark
    from ncd_ros.evaluation.peers.kinematic import KinematicRules

    folder = scratch / "benchmark"
    folder.mkdir()
    with (walking_dir / "moore2015_s15_pre.csv").open() as handle:
        lines = [next(handle) for _ in range(4001)]  # 40 s: training window and test
    (folder / "seconds.csv").write_text("".join(lines))
    (folder / "milliseconds.csv").write_text(lines[0] + "".join(
        f"{float(stamp) * 1000!r},{rest}" for stamp, rest in (line.split(",", 1) for line in lines[1:])))
    result = run_benchmark(folder, methods={"kinematic": KinematicRules})
    assert [protocol.label for protocol in result.protocols] == ["A seconds"] and result.rows
    assert result.skipped == ["milliseconds: samples are 10 time units apart (0.1 Hz if seconds): the time is not "
                              "in seconds (milliseconds would be 100 Hz); convert it to seconds"]
