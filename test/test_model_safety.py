"""A model file from elsewhere cannot run code, write files or exhaust memory, and damage is reported clearly.

``GaitModel.load`` reads with ``allow_pickle=False`` (numpy reads npz members in memory, never extracting
them), bounds the file and its unpacked size before numpy allocates, and validates every header field even
when the checksum is right, since the checksum proves integrity, not origin.
"""

from __future__ import annotations

import io
import json
import pickle
import re
import zipfile
from pathlib import Path

import numpy as np
import pytest

from ncd_ros.data.model_file import MAX_FILE_BYTES
from ncd_ros.data.model_file import checksum as _checksum
from ncd_ros.errors import ModelFileError
from ncd_ros.gait.model import MAX_MODES, GaitModel


class TouchOnUnpickle:
    """Unpickling this creates ``marker``: the canary for code run from a file."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return Path.touch, (self.marker,)


def tree(folder: Path) -> set[Path]:
    return set(folder.rglob("*"))


def npy_bytes(array: np.ndarray, allow_pickle: bool = False) -> bytes:
    buffer = io.BytesIO()
    np.save(buffer, array, allow_pickle=allow_pickle)
    return buffer.getvalue()


def test_a_pickle_that_would_run_code_is_refused_and_runs_nothing(tmp_path):
    marker = tmp_path / "pwned"
    bare = tmp_path / "bare_pickle.npz"
    bare.write_bytes(pickle.dumps(TouchOnUnpickle(marker)))
    inside = tmp_path / "pickle_inside.npz"
    with zipfile.ZipFile(inside, "w") as archive:  # an object array: numpy stores it as a pickle
        archive.writestr("header.npy", npy_bytes(np.array([TouchOnUnpickle(marker)], dtype=object), True))
        archive.writestr("checksum.npy", npy_bytes(np.zeros(3, dtype=np.uint8)))
    for path in (bare, inside):
        with pytest.raises(ModelFileError, match=re.escape(str(path))):
            GaitModel.load(path)
    assert not marker.exists()


@pytest.mark.parametrize("member", ["../../escaped.npy", "/tmp/ncd_absolute_escape.npy", "sub/../../up.npy"])
def test_member_names_that_point_outside_write_nothing_anywhere(member, dev_model_path, tmp_path):
    """With a valid checksum over every member: refused for the member no header field uses, and nothing is
    written where its name points (the archive is read in memory)."""
    folder = tmp_path / "a" / "b"
    folder.mkdir(parents=True)
    with np.load(dev_model_path, allow_pickle=False) as archive:
        contents = {name: archive[name] for name in archive.files}
    header = contents.pop("header").tobytes()
    contents.pop("checksum")
    arrays = {**contents, member.removesuffix(".npy"): np.arange(3.0)}
    path = folder / "model.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("header.npy", npy_bytes(np.frombuffer(header, dtype=np.uint8)))
        archive.writestr("checksum.npy", npy_bytes(np.frombuffer(_checksum(header, arrays).encode(), np.uint8)))
        for name, array in arrays.items():
            archive.writestr(f"{name}.npy", npy_bytes(array))
    before = tree(tmp_path)
    with pytest.raises(ModelFileError, match=re.escape(f"arrays ['{member.removesuffix('.npy')}'] that no field")):
        GaitModel.load(path)
    assert tree(tmp_path) == before
    assert not Path("/tmp/ncd_absolute_escape.npy").exists() and not (tmp_path / "escaped.npy").exists()


def test_a_huge_declared_array_is_refused_without_allocating_it(tmp_path):
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, {"descr": "<f8", "fortran_order": False, "shape": (10**13,)})
    path = tmp_path / "huge.npz"
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("header.npy", buffer.getvalue() + bytes(64))  # 80 TB declared, 64 bytes given
    with pytest.raises(ModelFileError, match=r"huge\.npz: member .header\.npy. declares 80000000000000 bytes"):
        GaitModel.load(path)


def test_a_zip_bomb_is_refused_before_it_is_unpacked(tmp_path):
    path = tmp_path / "bomb.npz"
    with zipfile.ZipFile(path, "w", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("header.npy", bytes(MAX_FILE_BYTES + 1))
    assert path.stat().st_size < MAX_FILE_BYTES // 100
    with pytest.raises(ModelFileError, match="unpacks to"):
        GaitModel.load(path)


@pytest.mark.parametrize("method", [zipfile.ZIP_BZIP2, zipfile.ZIP_LZMA])
def test_members_compressed_otherwise_than_numpy_writes_are_refused(method, dev_model_path, tmp_path):
    """zipfile unpacks a bzip2 block whole, whatever size the directory declares: a 41 kB file whose member claimed
    100 bytes took 855 MB to load (3.1 GB for a larger payload), the node's parameter callback stalled with it."""
    path = tmp_path / "recompressed.npz"
    with zipfile.ZipFile(dev_model_path) as source, zipfile.ZipFile(path, "w", compression=method) as archive:
        for name in source.namelist():
            archive.writestr(name, source.read(name))
    with pytest.raises(ModelFileError, match=r"compressed with (bzip2|lzma)"):
        GaitModel.load(path)


def test_a_bare_npy_array_is_not_a_model(tmp_path):
    path = tmp_path / "array.npy"
    np.save(path, np.arange(4.0))
    with pytest.raises(ModelFileError, match=r"not an \.npz archive"):
        GaitModel.load(path)


def test_a_flipped_byte_anywhere_is_a_clear_model_file_error(dev_model_path, tmp_path):
    """Every byte of the first member's header and of the central directory, every 16th byte elsewhere (a flip
    in the compression-method field once raised NotImplementedError)."""
    data = dev_model_path.read_bytes()
    for at in sorted({*range(64), *range(0, len(data), 16), *range(len(data) - 512, len(data))}):
        damaged = bytearray(data)
        damaged[at] ^= 0xFF
        path = tmp_path / "flipped.npz"
        path.write_bytes(bytes(damaged))
        try:
            GaitModel.load(path)
        except ModelFileError as error:
            assert "flipped.npz" in str(error) and "\n" not in str(error)
        # a flip in zip padding or an unused header field may leave a loadable file: that is fine


def crafted(dev_model_path: Path, path: Path, header_change=None, array_change=None) -> Path:
    """The dev model with a change and a checksum recomputed over it: what a foreign or edited file looks like."""
    with np.load(dev_model_path, allow_pickle=False) as archive:
        contents = {name: archive[name] for name in archive.files}
    header = json.loads(contents.pop("header").tobytes())
    contents.pop("checksum")
    if header_change:
        header_change(header)
    if array_change:
        array_change(contents)
    header_bytes = json.dumps(header).encode()
    np.savez(path, header=np.frombuffer(header_bytes, dtype=np.uint8),
             checksum=np.frombuffer(_checksum(header_bytes, contents).encode(), dtype=np.uint8), **contents)
    return path


def _set(*keys_and_value):
    *keys, value = keys_and_value

    def change(header):
        target = header
        for key in keys[:-1]:
            target = target[key]
        target[keys[-1]] = value
    return change


# Each of these loaded before and then crashed the estimator (ValueError, IndexError, ZeroDivisionError, ...)
# or the loader itself (AttributeError): a node given such a file on a parameter swap would have died.
CRAFTED_HEADERS = {
    "sample rate NaN": (_set("sample_rate_hz", float("nan")), "sample_rate_hz"),
    "velocity taps 0": (_set("velocity_taps", 0), "velocity_taps"),
    "velocity taps negative": (_set("velocity_taps", -2), "velocity_taps"),
    "dwell infinite": (_set("min_dwell_s", float("inf")), "min_dwell_s"),
    "fractional joint index": (_set("channels", 0, "joint_indices", [0.0, 1.5, 2, 3]), "joint_indices"),
    "no joint indices": (_set("channels", 0, "joint_indices", []), "joint_indices"),
    "state not the positions and velocities of the channel's joints": (
        _set("channels", 0, "joint_indices", [0, 1]), "state size"),
    "basis not text": (_set("channels", 0, "basis", 5), "basis"),
    "no channels": (_set("channels", []), "channels"),
    "transition of a channel that does not exist": (_set("transitions", 0, "channel", 5), "transitions"),
    "negative stride period": (_set("transitions", 0, "period_s", -1.0), "period"),
    "stride period infinite": (_set("transitions", 0, "period_s", float("inf")), "period"),
    "unknown velocity source": (_set("velocity_source", "psychic"), "velocity_source"),
    "more modes than UInt8 holds": (_set("channels", 0, "n_modes", MAX_MODES + 1), "modes"),
}


def test_a_header_that_is_not_a_json_object_is_refused(tmp_path):
    path = tmp_path / "list.npz"
    header = b"[1, 2]"
    np.savez(path, header=np.frombuffer(header, dtype=np.uint8),
             checksum=np.frombuffer(_checksum(header, {}).encode(), dtype=np.uint8))
    with pytest.raises(ModelFileError, match="header is not a JSON object"):
        GaitModel.load(path)


@pytest.mark.filterwarnings("ignore::numpy.exceptions.ComplexWarning")  # the checksum of a complex array
@pytest.mark.parametrize("bad", ["nan", "inf", "text", "complex"])
def test_crafted_arrays_with_a_valid_checksum_are_refused(bad, dev_model_path, tmp_path):
    def change(arrays):
        weights = arrays["channel0_weights"]
        arrays["channel0_weights"] = {"nan": np.full_like(weights, np.nan), "inf": np.full_like(weights, np.inf),
                                      "text": weights.astype("<U8"), "complex": weights.astype(np.complex128)}[bad]
    path = crafted(dev_model_path, tmp_path / "arrays.npz", array_change=change)
    with pytest.raises(ModelFileError, match=r"finite floats|holds <U8 data|holds <c16 data"):
        GaitModel.load(path)


@pytest.mark.parametrize(("array", "value", "field"), [("channel0_weights", 1e300, "channel0_weights"),
                                                        ("voter0_bias", -1e300, "voter0_bias"),
                                                        ("channel0_state_scale", 1e-300, "channel0_state_scale")])
def test_finite_but_absurd_coefficients_are_refused(array, value, field, dev_model_path, tmp_path):
    """Finite, so the finite check let them through: weights of 1e300 made the channel's mode the same for every
    state (the scores overflow, or one row swamps the rest) and ``ncd evaluate`` scored the file, exit status 0."""
    def change(arrays):
        arrays[array] = np.full_like(arrays[array], value)
    path = crafted(dev_model_path, tmp_path / "absurd.npz", array_change=change)
    with pytest.raises(ModelFileError, match=f"{field}.* must lie in"):
        GaitModel.load(path)


# Each of these was accepted with a valid checksum: the node then answered only 255 and its sample buffer grew
# without bound (velocity_taps), or the dwell and rate arithmetic overflowed.
RANGE_HEADERS = {
    "velocity taps 10**9": (_set("velocity_taps", 10**9), "velocity_taps"),
    "dwell 1e300": (_set("min_dwell_s", 1e300), "min_dwell_s"),
    "sample rate 1e300": (_set("sample_rate_hz", 1e300), "sample_rate_hz"),
    "sample rate 1e-300": (_set("sample_rate_hz", 1e-300), "sample_rate_hz"),
    "event offset 1e300": (_set("transitions", 0, "offset_s", 1e300), "transitions"),
    "transition with a field no transition has": (_set("transitions", 0, "script", "x"), "transitions"),
    "training not an object": (_set("training", [1, 2]), "training"),
    "joint name 10 kB long": (_set("joint_names", 0, "x" * 10_000), "joint_names"),
    "reference angle 1e300": (_set("position_reference", 0, 1e300), "position_reference"),
    "reference for fewer joints": (_set("position_reference", [0.1, 0.2]), "position_reference"),
    "offset time constant negative": (_set("offset_time_constant_s", -4.0), "offset_time_constant_s"),
    "offset time constant 1e300": (_set("offset_time_constant_s", 1e300), "offset_time_constant_s"),
}


def _feature_count_as(kind):
    """The channel's own (right) feature count, written as text (the message said "n_features 10, but ... gives
    10": a string is unequal to the int it prints as) or as a float (accepted, unlike every other count)."""
    def change(header):
        header["channels"][0]["n_features"] = kind(header["channels"][0]["n_features"])
    return change


def _self_transition(header):
    """A switch from a mode to itself, which no mode filter makes: an event that can never come, loaded silently."""
    header["transitions"][0]["target"] = header["transitions"][0]["source"]


RANGE_HEADERS |= {"self-transition": (_self_transition, "two different modes")}


def test_voters_may_name_an_event_no_channel_transition_names(dev_model, dev_recordings, tmp_path):
    """What training writes when the chosen channel holds three of the four events (a 3-mode channel over all
    joints) and its voters the fourth; a check that refused it refused models ``ncd train`` had just written."""
    from dataclasses import replace

    from ncd_ros.gait.estimator import StreamingEstimator

    voters = tuple(replace(t, event="left_hop") if i == 0 else t for i, t in enumerate(dev_model.voter_transitions))
    replace(dev_model, voter_transitions=voters).save(tmp_path / "voter_event.npz")
    model = GaitModel.load(tmp_path / "voter_event.npz")
    assert model.votes_needed["left_hop"] == 1  # one transition names it: its switches pass straight through
    joints = dev_recordings[0].joints
    hops = [e for e in StreamingEstimator(model).run(joints.stamps, joints.positions).events if e.name == "left_hop"]
    assert len(hops) > 20  # about one per stride of the 57 s recording
RANGE_HEADERS |= {"feature count as text": (_feature_count_as(str), r"n_features '\d+', but"),
                  "feature count as a float": (_feature_count_as(float), r"n_features \d+\.0, but")}


@pytest.mark.parametrize("case", sorted({**CRAFTED_HEADERS, **RANGE_HEADERS}))
def test_a_crafted_header_with_a_valid_checksum_is_refused_naming_the_field(case, dev_model_path, tmp_path):
    change, field = {**CRAFTED_HEADERS, **RANGE_HEADERS}[case]
    path = crafted(dev_model_path, tmp_path / "crafted.npz", header_change=change)
    with pytest.raises(ModelFileError, match=field):
        GaitModel.load(path)


def test_a_lift_too_large_to_build_is_refused_from_the_header_before_anything_is_built(
        dev_model_path, tmp_path, monkeypatch):
    """A few-kB file with a valid checksum: 64 joints in one channel with a cubic lift would need 357,760
    features per mode (and 1,000 state coordinates 17 GB of lift tables) if the loader built the lift first."""
    joints = [f"joint{i}" for i in range(64)]

    def change(header):
        header["joint_names"] = joints
        header["channels"] = [{"name": "all", "joint_indices": list(range(64)), "basis": "constant+linear+cubic",
                               "n_modes": 2, "n_features": 357_889}]
        header["transitions"] = []
        header["voters"], header["voter_transitions"] = [], []
        header["position_reference"] = []  # no offset tracking: nothing else about the joints to check
    built = []
    monkeypatch.setattr("ncd_ros.method.basis._monomials", lambda *args: built.append(args) or [])
    path = crafted(dev_model_path, tmp_path / "cubic.npz", header_change=change, array_change=lambda a: a.clear())
    assert path.stat().st_size < 10_000
    with pytest.raises(ModelFileError, match="lifts to 357889 features"):
        GaitModel.load(path)
    assert built == []


def zip_model(path: Path, members: dict[str, bytes]) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in members.items():
            archive.writestr(name, data)
    return path


def test_a_deeply_nested_header_is_one_clear_error(tmp_path):
    """It raised RecursionError (before the checksum is looked at), which the node's parameter callback let through."""
    header = b"[" * 100_000 + b"]" * 100_000
    path = zip_model(tmp_path / "nested.npz", {"header.npy": npy_bytes(np.frombuffer(header, np.uint8)),
                                               "checksum.npy": npy_bytes(np.zeros(64, np.uint8))})
    with pytest.raises(ModelFileError, match="nested too deeply"):
        GaitModel.load(path)


@pytest.mark.parametrize("member", ["text", "structured", "header_not_npy", "object_free_bytes"])
def test_members_of_odd_types_are_one_clear_error(member, dev_model_path, tmp_path):
    """A string or structured array member made the checksum raise ValueError/TypeError (outside any try); a
    header stored as a plain zip member (not .npy) came back from numpy as bytes: AttributeError."""
    with zipfile.ZipFile(dev_model_path) as archive:
        members = {name: archive.read(name) for name in archive.namelist()}
    if member == "text":
        members["extra.npy"] = npy_bytes(np.array(["a", "b"]))
    elif member == "structured":
        members["extra.npy"] = npy_bytes(np.zeros(2, dtype=[("a", "<f8"), ("b", "<i4")]))
    elif member == "header_not_npy":
        members["header"] = members.pop("header.npy")
    else:
        members["notes.txt"] = b"hello"
    path = zip_model(tmp_path / "odd.npz", members)
    with pytest.raises(ModelFileError, match=r"odd\.npz: .*(not plain numbers|not an \.npy array)"):
        GaitModel.load(path)


def test_a_fifo_or_a_folder_is_refused_without_blocking(tmp_path):
    """open() on a FIFO blocks until a writer comes: the node hung on its executor thread."""
    import os

    fifo = tmp_path / "model.fifo"
    os.mkfifo(fifo)
    with pytest.raises(ModelFileError, match="a FIFO, not a model file"):
        GaitModel.load(fifo)
    with pytest.raises(ModelFileError, match="a directory, not a model file"):
        GaitModel.load(tmp_path)


def test_an_archive_of_too_many_members_is_refused_from_its_end_record(tmp_path):
    """Parsing the directory of a 10 MB archive of empty members took seconds: its declared count decides."""
    path = zip_model(tmp_path / "members.npz", {f"{i}.npy": b"" for i in range(300)})
    with pytest.raises(ModelFileError, match="300 archive members"):
        GaitModel.load(path)
