"""The model file: lossless round trip, no pickle, and clear errors for files that do not fit."""

import json
import zipfile

import numpy as np
import pytest

from ncd_ros.errors import ModelFileError
from ncd_ros.gait.estimator import StreamingEstimator
from ncd_ros.gait.model import GaitModel


def test_round_trip_gives_the_same_model_and_output(dev_model, dev_model_path, dev_recordings, tmp_path):
    copy = tmp_path / "copy.npz"
    dev_model.save(copy)
    loaded = GaitModel.load(copy)
    assert loaded.model_id == dev_model.model_id
    assert loaded.transitions == dev_model.transitions and loaded.mode_names == dev_model.mode_names
    joints = dev_recordings[1].window(0, 10).joints
    a = StreamingEstimator(dev_model).run(joints.stamps, joints.positions)
    b = StreamingEstimator(loaded).run(joints.stamps, joints.positions)
    np.testing.assert_array_equal(a.modes, b.modes)
    assert a.events == b.events
    with np.load(dev_model_path, allow_pickle=False) as archive:  # plain arrays only
        assert all(archive[name].dtype != object for name in archive.files)


def rewrite(source, target, change):
    with np.load(source, allow_pickle=False) as archive:
        contents = {name: archive[name] for name in archive.files}
    change(contents)
    np.savez(target, **contents)


def header_edit(**fields):
    def change(contents):
        header = json.loads(contents["header"].tobytes())
        header.update(fields)
        contents["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    return change


def test_truncated_file_is_reported(dev_model_path, tmp_path):
    broken = tmp_path / "truncated.npz"
    broken.write_bytes(dev_model_path.read_bytes()[:-200])
    with pytest.raises(ModelFileError, match="truncated"):
        GaitModel.load(broken)


def test_other_format_version_is_reported_with_what_to_do(dev_model_path, tmp_path):
    """A newer file needs a newer ncd_ros (the message said only "re-train"); a version that is no number cannot
    be newer."""
    other = tmp_path / "v99.npz"
    rewrite(dev_model_path, other, header_edit(format_version=99))
    with pytest.raises(ModelFileError, match=r"version 99 but this ncd_ros reads version 4; upgrade ncd_ros to "
                                             r"read it, or re-train"):
        GaitModel.load(other)
    rewrite(dev_model_path, other, header_edit(format_version="5"))
    with pytest.raises(ModelFileError, match=r"version '5' but this ncd_ros reads version 4; re-train"):
        GaitModel.load(other)


@pytest.mark.parametrize("version", [1, 2, 3], ids=["v1 before stride-scaled offsets", "v2 before offset tracking",
                                                  "v3 before voters"])
def test_a_file_of_an_earlier_format_version_is_refused_with_what_to_do(version, dev_model_path, tmp_path):
    old = tmp_path / f"v{version}.npz"

    def as_earlier_version(contents):
        header = json.loads(contents["header"].tobytes())
        header["format_version"] = version
        del header["voters"], header["voter_transitions"]  # from version 4 on
        if version <= 2:
            del header["position_reference"], header["offset_time_constant_s"]  # from version 3 on
        if version == 1:
            for transition in header["transitions"]:
                del transition["period_s"]  # from version 2 on
        contents["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)

    rewrite(dev_model_path, old, as_earlier_version)
    with pytest.raises(ModelFileError, match=rf"version {version} but this ncd_ros reads version 4.*re-train"):
        GaitModel.load(old)


def test_corrupted_arrays_fail_the_checksum(dev_model_path, tmp_path):
    corrupted = tmp_path / "corrupted.npz"
    rewrite(dev_model_path, corrupted, lambda c: c.__setitem__("channel0_bias", c["channel0_bias"] + 1.0))
    with pytest.raises(ModelFileError, match="checksum"):
        GaitModel.load(corrupted)


def test_model_for_other_joints_is_refused_naming_them(dev_model_path):
    with pytest.raises(ModelFileError, match=r"missing.*left_hip"):
        GaitModel.load(dev_model_path, joint_names=["hip_l", "knee_l", "right_hip", "right_knee"])


def test_a_pickle_or_a_foreign_archive_cannot_load(tmp_path):
    import pickle

    evil = tmp_path / "evil.npz"
    np.save(tmp_path / "obj.npy", np.array([{"x": 1}], dtype=object), allow_pickle=True)
    with zipfile.ZipFile(evil, "w") as archive:
        archive.write(tmp_path / "obj.npy", "header.npy")
    with pytest.raises(ModelFileError):
        GaitModel.load(evil)
    raw_pickle = tmp_path / "model.npz"
    raw_pickle.write_bytes(pickle.dumps({"format": "ncd_ros.gait_model"}))
    with pytest.raises(ModelFileError):
        GaitModel.load(raw_pickle)
