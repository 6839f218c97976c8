"""The SLIP model file has the gait model's discipline: version, checksum, closed-form shape and range checks,
one loader; each kind of model file, given where the other is read, says what it is and which command reads it.

Each case once gave a traceback (BadZipFile, AttributeError, KeyError, ValueError, IndexError) or a run that
"succeeded" with ``mean_speed: null`` (NaN operators); SLIP outputs were written with mode 0600 whatever the umask.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import REPO, assert_one_line_exit_2, ncd, ncd_here

from ncd_ros.data.model_file import checksum
from ncd_ros.errors import ModelFileError
from ncd_ros.gait.model import GaitModel
from ncd_ros.slip.expert import simulate_raibert
from ncd_ros.slip.learn import train
from ncd_ros.slip.model import HybridKoopmanModel


@pytest.fixture(scope="module")
def slip_path(tmp_path_factory) -> Path:
    return train(simulate_raibert(30.0, seed=0)).save(tmp_path_factory.mktemp("slip") / "slip.npz")


def parts(path: Path) -> tuple[dict, dict[str, np.ndarray]]:
    with np.load(path, allow_pickle=False) as data:
        contents = {name: data[name] for name in data.files}
    header = json.loads(contents.pop("header").tobytes())
    contents.pop("checksum")
    return header, contents


def signed(path: Path, header, arrays: dict[str, np.ndarray]) -> Path:
    raw = json.dumps(header).encode()
    np.savez(path, header=np.frombuffer(raw, np.uint8),
             checksum=np.frombuffer(checksum(raw, arrays).encode(), np.uint8), **arrays)
    return path


def test_a_saved_file_loads_the_same_and_gets_the_umask_permissions(slip_path, tmp_path):
    model = HybridKoopmanModel.load(slip_path)
    copy = model.save(tmp_path / "copy.npz")
    np.testing.assert_array_equal(HybridKoopmanModel.load(copy).operators, model.operators)
    umask = os.umask(0o022)
    os.umask(umask)
    assert copy.stat().st_mode & 0o777 == 0o666 & ~umask


@pytest.mark.parametrize("damage", ["truncated", "flipped"])
def test_damaged_files_are_one_model_file_error(damage, slip_path, tmp_path):
    data = bytearray(slip_path.read_bytes())
    path = tmp_path / f"{damage}.npz"
    for at in range(0, len(data), max(1, len(data) // 97)):
        if damage == "truncated":
            path.write_bytes(bytes(data[:at]))
        else:
            flipped = bytearray(data)
            flipped[at] ^= 0xFF
            path.write_bytes(bytes(flipped))
        try:
            HybridKoopmanModel.load(path)
        except ModelFileError as error:
            assert str(path) in str(error) and "\n" not in str(error)


CRAFTED = {
    "list header": (lambda h, a: [1, 2], "not a JSON object"),
    "missing keys": (lambda h, a: {"format": h["format"], "format_version": h["format_version"]}, "n_modes"),
    "dt zero": (lambda h, a: {**h, "dt": 0.0}, "dt"),
    "dt text": (lambda h, a: {**h, "dt": "0.01"}, "dt"),
    "dt NaN": (lambda h, a: {**h, "dt": float("nan")}, "dt"),
    "10**6 modes": (lambda h, a: {**h, "n_modes": 10**6}, "n_modes"),
    "basis unknown": (lambda h, a: {**h, "basis": "constant+magic"}, "basis"),
    "basis larger than its arrays": (lambda h, a: {**h, "basis": "constant+linear+cubic"}, "n_features"),
}


@pytest.mark.parametrize("case", sorted(CRAFTED))
def test_a_crafted_header_with_a_valid_checksum_is_refused_naming_the_field(case, slip_path, tmp_path):
    change, field = CRAFTED[case]
    header, arrays = parts(slip_path)
    path = signed(tmp_path / "crafted.npz", change(header, arrays), arrays)
    with pytest.raises(ModelFileError, match=field):
        HybridKoopmanModel.load(path)


@pytest.mark.parametrize("array", ["operators", "indicator_weights", "scale"])
def test_non_finite_arrays_with_a_valid_checksum_are_refused(array, slip_path, tmp_path):
    """NaN operators once loaded and the closed loop "succeeded" with mean_speed: null."""
    header, arrays = parts(slip_path)
    arrays[array] = np.full_like(arrays[array], np.nan)
    path = signed(tmp_path / "nan.npz", header, arrays)
    with pytest.raises(ModelFileError, match=f"{array} must hold finite floats"):
        HybridKoopmanModel.load(path)
    assert_one_line_exit_2(ncd("slip", "control", "--model", path, "--seconds", 1), "ncd slip control: error: ",
                           "finite floats")


def test_an_array_the_header_does_not_describe_is_refused(slip_path, tmp_path):
    """A file of ours holds only the arrays its header accounts for; an 8 MB extra member loaded silently."""
    header, arrays = parts(slip_path)
    path = signed(tmp_path / "extra.npz", header, {**arrays, "payload": np.zeros(2**20)})
    with pytest.raises(ModelFileError, match=re.escape("arrays ['payload'] that no field of the header uses")):
        HybridKoopmanModel.load(path)


def test_a_format_1_file_says_to_re_train(slip_path, tmp_path):
    """Format 1 stored its header as text and had no checksum."""
    header, arrays = parts(slip_path)
    old = tmp_path / "v1.npz"
    np.savez(old, header=np.array(json.dumps({**header, "format_version": 1})), **arrays)
    with pytest.raises(ModelFileError, match=r"SLIP model format version 1 .* `ncd slip train`"):
        HybridKoopmanModel.load(old)


def test_each_kind_of_model_file_names_itself_and_its_commands_where_the_other_is_read(slip_path, dev_model_path):
    with pytest.raises(ModelFileError, match=r"this is a SLIP model file, read by `ncd slip control`"):
        GaitModel.load(slip_path)
    with pytest.raises(ModelFileError, match=r"this is a gait model file, read by `ncd evaluate`, `ncd info`"):
        HybridKoopmanModel.load(dev_model_path)
    assert_one_line_exit_2(ncd_here("info", slip_path), "SLIP model file", "ncd slip control")
    assert_one_line_exit_2(ncd_here("slip", "evaluate", "--model", dev_model_path), "gait model file", "ncd info")


def test_cli_and_node_give_one_line_for_a_truncated_slip_model(slip_path, tmp_path):
    truncated = tmp_path / "truncated.npz"
    truncated.write_bytes(slip_path.read_bytes()[:-300])
    assert_one_line_exit_2(ncd("slip", "control", "--model", truncated, "--seconds", 1), str(truncated))
    node = subprocess.run([sys.executable, "-m", "ncd_ros.ros.slip_mpc_node", "--ros-args", "-p",
                           f"model_path:={truncated}"], cwd=REPO, capture_output=True, text=True, timeout=60)
    assert_one_line_exit_2(node, str(truncated))


def test_slip_control_writes_its_plot_with_the_umask_permissions(slip_path, tmp_path):
    plot = tmp_path / "run.png"
    result = ncd("slip", "control", "--model", slip_path, "--seconds", 1, "--plot", plot)
    assert result.returncode == 0, result.stderr
    umask = os.umask(0o022)
    os.umask(umask)
    assert plot.stat().st_mode & 0o777 == 0o666 & ~umask and plot.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.png"]


@pytest.mark.parametrize(("array", "value"), [("operators", 1e300), ("indicator_weights", -1e300), ("scale", 1e-300)])
def test_finite_but_absurd_arrays_are_refused(array, value, slip_path, tmp_path):
    """Finite, so the finite check let them through, though no trained hopper has numbers beyond a few dozen."""
    header, arrays = parts(slip_path)
    arrays[array] = np.full_like(arrays[array], value)
    path = signed(tmp_path / "absurd.npz", header, arrays)
    with pytest.raises(ModelFileError, match=f"array {array} must lie in"):
        HybridKoopmanModel.load(path)
