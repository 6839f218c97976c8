"""`ncd train`, `ncd evaluate --json --plot` and `ncd info` as a user runs them, and their one-line errors."""

import itertools
import json

import pytest
from conftest import REPO, assert_one_line_exit_2, ncd, ncd_here

from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S


def test_train_evaluate_info_end_to_end(walking_dir, tmp_path):
    model = tmp_path / "model.npz"
    pre = walking_dir / "moore2015_s15_pre.csv"
    trained = ncd("train", pre, "-o", model, "--start", 5, "--duration", 20)
    assert trained.returncode == 0, trained.stderr
    assert "candidates" in trained.stdout and "left_heel_strike" in trained.stdout
    assert "cost" in trained.stderr  # the candidates with their scores
    assert "s of samples (the recording ends" not in trained.stderr
    assert "not usable" not in trained.stderr  # as with the truth played backwards (test_units_and_writers.py)
    plot = tmp_path / "segmentation.png"
    evaluated = ncd("evaluate", pre, "--model", model, "--start", 25, "--json", "--plot", plot)
    assert evaluated.returncode == 0, evaluated.stderr
    report = json.loads(evaluated.stdout)
    assert report["tolerance_ms"] == DEFAULT_TOLERANCE_S * 1000
    assert set(report["events"]["left_heel_strike"]) >= {
        "emitted", "truth", "matched", "false_positives", "false_negatives", "offset_ms_mean", "offset_ms_std",
        "offset_ms_mae", "delay_ms_mean", "delay_ms_p95"}
    assert abs(report["duration_s"] - 32.0) < 0.1 and report["n_modes"] >= 2
    assert plot.stat().st_size > 10_000
    for side in ("left", "right"):  # the gait phase against the truth phase, % of the stride
        assert 0 < report["phase"][side]["rmse_pct"] < 5 and report["phase"][side]["coverage"] > 0.95
    text = ncd("evaluate", pre, "--model", model, "--start", 25)
    assert text.returncode == 0, text.stderr
    assert f"gait phase RMSE, % of stride: left {report['phase']['left']['rmse_pct']:.1f}" in text.stdout
    info = ncd("info", model, "--json")
    assert info.returncode == 0 and json.loads(info.stdout)["joint_names"][0] == "left_hip"
    summary = json.loads(info.stdout)  # each vote names its voter by the index the voter is listed with
    assert [voter["voter"] for voter in summary["voters"]] == list(range(len(summary["voters"])))
    assert summary["votes"] and {vote["voter"] for vote in summary["votes"]} <= set(range(len(summary["voters"])))


def test_errors_are_one_line_with_exit_status_2(walking_dir, tmp_path):
    truncated = tmp_path / "bad.npz"
    truncated.write_bytes(b"PK\x03\x04 not really")
    cases = [
        ncd("info", truncated),
        ncd("evaluate", walking_dir / "moore2015_s15_pre.csv", "--model", tmp_path / "missing.npz"),
        ncd("train", walking_dir / "moore2015_s15_pre.csv", "-o", tmp_path / "m.npz", "--duration", 0.02),
        ncd("train", walking_dir / "moore2015_s15_pre.csv"),  # -o missing
        ncd("evaluate", walking_dir / "moore2015_s15_pre.csv", "--model", "m.npz", "--tolerance-ms", "-1"),
        ncd("bench-node", "--model", "m.npz", "--recording", "r.csv", "--rate", "inf"),
    ]
    for result in cases:
        assert result.returncode == 2, result.stderr
        assert len(result.stderr.strip().splitlines()) == 1 and "Traceback" not in result.stderr, result.stderr
    assert "another kind of file, or a truncated one" in cases[0].stderr
    # an end before the start was blamed on the recording's length ("of a 22.0 s recording")
    assert_one_line_exit_2(ncd("evaluate", walking_dir / "moore2015_s15_pre.csv", "--model", "m.npz", "--start", 30,
                               "--end", 20), "--end 20 is not after --start 30")
    assert not (tmp_path / "m.npz").exists()


def test_the_shipped_training_config_is_the_defaults_and_unknown_keys_are_named(tmp_path):
    import inspect

    from ncd_ros.cli.gait import _config
    from ncd_ros.errors import InputDataError
    from ncd_ros.gait.presets import PRESETS
    from ncd_ros.gait.training import GaitNCD

    defaults = {name: p.default for name, p in inspect.signature(GaitNCD).parameters.items()}
    defaults.update({key: PRESETS["auto"][key] for key in ("bases", "windows_s", "cluster_fractions")})
    for key, value in _config(str(REPO / "config" / "train.yaml")).items():
        assert (tuple(value) if isinstance(value, list) else value) == defaults[key], key
    typo = tmp_path / "typo.yaml"
    typo.write_text("window_s: [0.1]\n")
    try:
        _config(str(typo))
    except InputDataError as error:
        assert "window_s" in str(error) and "windows_s" in str(error)
    else:
        raise AssertionError("an unknown key must be refused")


def test_train_says_when_the_recording_ends_inside_the_training_window(walking_dir, tmp_path):
    """It trained on what was there and said only "trained on 17.0 s" (not what was asked for)."""
    import re

    trained = ncd("train", walking_dir / "moore2015_s15_pre.csv", "-o", tmp_path / "model.npz", "--start", 40,
                  "--duration", 20, "--preset", "2-mode", "--quiet")
    assert trained.returncode == 0, trained.stderr
    assert re.search(r"ncd train: warning: \S+moore2015_s15_pre\.csv: the training window \[40 s, 60 s\) holds only "
                     r"1\d\.\d s of samples \(the recording ends, or has a gap, inside it\): trained on those",
                     trained.stderr), trained.stderr


def test_train_says_when_no_truth_was_available(walking_dir, tmp_path):
    from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv

    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    blind = tmp_path / "blind.csv"
    write_walking_csv(WalkingTable(blind, table.joints, None, None), blind)
    trained = ncd("train", blind, "-o", tmp_path / "model.npz", "--start", 5, "--duration", 20)
    assert trained.returncode == 0, trained.stderr
    assert "no contact truth in the training window" in trained.stderr  # a warning, on stderr like the others
    assert "regularity of its switch cycle" in trained.stderr and "cycle cost" in trained.stdout
    assert "foot force or contact signals" not in trained.stderr  # there are none


def test_train_and_evaluate_say_what_is_wrong_with_a_force_in_kilonewtons(walking_dir, dev_model_path, tmp_path):
    """A force in kN never crosses 50 N: training said only "train on a recording with contact truth" (it has
    force columns), and evaluate printed "FP 44 4400.0%" for 44 events against no truth event."""
    from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv

    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    kilonewtons = tmp_path / "kN.csv"
    write_walking_csv(WalkingTable(kilonewtons, table.joints, {side: f / 1000 for side, f in table.force.items()},
                                   None), kilonewtons)
    trained = ncd("train", kilonewtons, "-o", tmp_path / "model.npz", "--start", 5, "--duration", 20, "--quiet")
    assert trained.returncode == 0, trained.stderr
    assert "foot force or contact signals, but they make no heel strike or toe-off" in trained.stderr
    assert "in N, positive upward, and cross 50 N" in trained.stderr
    scored = ncd("evaluate", kilonewtons, "--model", dev_model_path, "--start", 25)
    assert scored.returncode == 0, scored.stderr
    rows = [line.split() for line in scored.stdout.splitlines() if line.startswith(("left_", "right_"))]
    assert rows and all(cells[1] == "0" and cells[3] == "-" and cells[5] == "-" for cells in rows), scored.stdout


def test_a_csv_is_read_in_the_models_joint_order_as_a_bag_is(walking_dir, tmp_path):
    """A model trained with the joints in another order (or a subset) scores a CSV as it scores the same data in a
    bag, where joints are found by name: the CSV's fixed columns are picked by name too, not fed in file order."""
    csv = walking_dir / "moore2015_s15_pre.csv"
    model = tmp_path / "reordered.npz"
    order = ["right_hip", "right_knee", "left_hip", "left_knee"]
    assert ncd("train", csv, "-o", model, "--start", 5, "--duration", 15, "--preset", "2-mode",
               "--joint-names", *order).returncode == 0
    assert ncd("import-csv", csv, tmp_path / "bag").returncode == 0
    reports = [ncd("evaluate", source, "--model", model, "--start", 20, "--json") for source in (csv, tmp_path / "bag")]
    assert all(r.returncode == 0 for r in reports), [r.stderr for r in reports]
    from_csv, from_bag = (json.loads(r.stdout)["events"] for r in reports)
    assert from_csv == from_bag
    assert from_csv["left_heel_strike"]["false_negatives"] <= 1  # the right joints reached the right channels


def test_bad_training_parameters_are_refused_before_the_recording_is_read(tmp_path):
    missing = tmp_path / "not_read.csv"  # never opened: the parameters are refused first
    for config, names in (("windows_s: abc", "windows_s"), ("dwell_options_s: [.nan]", "dwell_options_s"),
                          ("bases: [bogus]", "bases"), ("random_state: x", "random_state"),
                          ("joint_names: 5", "joint_names"), ("step_s: 0\nridge: -1", "step_s, ridge")):
        path = tmp_path / "config.yaml"
        path.write_text(config + "\n")
        result = ncd_here("train", missing, "-o", tmp_path / "m.npz", "--config", path)
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert str(path) in result.stderr and all(f"{name} must be" in result.stderr for name in names.split(", "))
    repeated = ncd_here("train", missing, "-o", tmp_path / "m.npz", "--joint-names", "left_hip", "left_hip")
    assert repeated.returncode == 2 and "--joint-names: joint names 'left_hip' given twice" in repeated.stderr
    path.write_text("joint_names: [left_hip, left_hip, right_hip, right_knee]\n")  # blamed on the config
    repeated = ncd_here("train", missing, "-o", tmp_path / "m.npz", "--config", path)
    assert repeated.returncode == 2 and f"{path}: joint_names: joint names 'left_hip' given twice" in repeated.stderr
    # names a model file may not hold: they were trained on, written, and refused when the model was read
    invisible = ncd_here("train", missing, "-o", tmp_path / "m.npz", "--joint-names", "left\u00a0hip", "left_knee")
    assert_one_line_exit_2(invisible, "--joint-names: joint names 'left\\xa0hip' hold a control character")
    blank = ncd_here("train", missing, "-o", tmp_path / "m.npz", "--joint-names", " ", "left_knee")  # no joint's
    assert_one_line_exit_2(blank, "--joint-names: joint names ' ' hold", "or are blank")
    path.write_text('transition_names: {all1->all2: "left\\theel"}\n')
    assert_one_line_exit_2(ncd_here("train", missing, "-o", tmp_path / "m.npz", "--config", path),
                           "transition_names must be a mapping of transitions to printable event names")
    assert not (tmp_path / "m.npz").exists()


def test_an_output_that_is_an_input_or_another_output_is_refused_even_with_force(dev_model_path, tmp_path):
    """With --force the input would be written over (a recording replaced by a model, a model by a CSV)."""
    import shutil

    model = tmp_path / "model.npz"
    shutil.copy(dev_model_path, model)
    before = model.read_bytes()
    for arguments in (("train", model, "-o", model, "--force"),
                      ("evaluate", tmp_path / "r.csv", "--model", model, "--events-csv", model, "--force"),
                      ("evaluate", tmp_path / "r.csv", "--model", model, "--plot", tmp_path / "same.png",
                       "--events-csv", tmp_path / "." / "same.png")):
        result = ncd_here(*arguments)
        assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1, result.stderr
        assert "also an input" in result.stderr or "two outputs" in result.stderr
    assert model.read_bytes() == before and not (tmp_path / "same.png").exists()


def test_an_output_inside_an_input_bag_folder_is_refused_even_with_force(dev_model_path, tmp_path):
    """A bag is a folder: `-o bag/bag_0.mcap --force` or `--events-csv bag/metadata.yaml --force` replaced the
    recording's data or metadata with a model or a CSV and exited 0, and so did a bag named by its data file (an
    output inside another bag's folder is refused too). A symlink inside the bag is its entry that a write would
    replace; a plain folder given as input is no bag and keeps its own error."""
    import shutil

    bag = tmp_path / "bag"
    shutil.copytree(REPO / "bags" / "synth_walk", bag)
    (bag / "link.npz").symlink_to(tmp_path / "elsewhere.npz")
    before = {path: path.read_bytes() for path in bag.iterdir() if not path.is_symlink()}
    data = next(bag.glob("*.mcap"))
    for arguments in (("train", bag, "-o", data, "--force"),
                      ("train", bag, "-o", bag / "link.npz", "--force"),
                      ("evaluate", bag, "--model", dev_model_path, "--events-csv", bag / "metadata.yaml", "--force"),
                      ("evaluate", bag, "--model", dev_model_path, "--plot", bag / "p.png"),
                      ("evaluate", data, "--model", dev_model_path, "--events-csv", bag / "metadata.yaml", "--force"),
                      ("train", data, "-o", bag / "metadata.yaml", "--force")):  # the bag named by its data file
        assert_one_line_exit_2(ncd_here(*arguments), "inside the input bag", str(bag))
    assert {path: path.read_bytes() for path in bag.iterdir() if not path.is_symlink()} == before
    assert not (tmp_path / "elsewhere.npz").exists() and not (bag / "p.png").exists()
    other = tmp_path / "other"
    shutil.copytree(bag, other, symlinks=True)
    (other / "sub").mkdir()
    for output in (next(other.glob("*.mcap")), other / "sub" / "m.npz"):  # in another bag, or below one
        assert_one_line_exit_2(ncd_here("train", bag, "-o", output, "--force"), "inside the bag folder", str(other))
    kept = tmp_path / "kept" / data.name  # the bag's storage file a link to one kept elsewhere
    kept.parent.mkdir()
    data.rename(kept)
    data.symlink_to(kept)
    before_kept = kept.read_bytes()
    assert_one_line_exit_2(ncd_here("evaluate", bag, "--model", dev_model_path, "--events-csv", kept, "--force"),
                           "inside the input bag")
    assert kept.read_bytes() == before_kept
    plain = tmp_path / "plain"
    plain.mkdir()
    assert_one_line_exit_2(ncd_here("train", plain, "-o", plain / "m.npz"), "a folder without metadata.yaml")


def test_a_training_record_nested_hundreds_deep_is_refused_in_one_line(dev_model, tmp_path):
    """A crafted file's record nested 500 deep ended `ncd info` in a RecursionError, and once its printing was
    made flat, 980 deep still did (in json.dumps); a model's header nests 4 levels, the loader now refuses 17
    (a header of 500 is refused the same way, whatever reads it)."""
    from dataclasses import replace

    for levels in (13, 500):
        deep: dict = {}
        for _ in range(levels):
            deep = {"a": deep}
        path = tmp_path / f"deep{levels}.npz"
        replace(dev_model, training={**dev_model.training, "nested": deep}).save(path)
        if levels == 13:  # 16 levels with the header, the record and the innermost {}
            assert ncd("info", path).returncode == 0
        else:
            assert_one_line_exit_2(ncd("info", path), "nested more than 16 levels deep")


def test_a_crafted_file_cannot_write_control_characters_to_the_terminal(dev_model, tmp_path):
    """`ncd info` printed a training record's strings and keys raw (an escape sequence clears the screen or
    rewrites what is shown); names with control characters loaded, and reached topics and logs."""
    from dataclasses import replace

    path = tmp_path / "escape.npz"
    replace(dev_model, training={**dev_model.training, "source": "\x1b[2Jgood.csv", "\x1b]0;title\x07": 1}).save(path)
    result = ncd("info", path)
    assert result.returncode == 0, result.stderr[-300:]
    assert "\x1b" not in result.stdout and "\x07" not in result.stdout
    assert "source: \\x1b[2Jgood.csv" in result.stdout and "\\x1b]0;title\\x07: 1" in result.stdout
    renamed = tmp_path / "renamed.npz"
    replace(dev_model, joint_names=("left_hip\x1b[1A", *dev_model.joint_names[1:])).save(renamed)
    assert_one_line_exit_2(ncd("info", renamed), "joint_names must be 1 to")


def test_flags_win_over_the_same_data_keys_in_the_config(walking_dir, tmp_path):
    """`--joint-names` beside a config with `joint_names` left the key in the config: a TypeError from GaitNCD."""
    config = tmp_path / "config.yaml"
    config.write_text("joint_names: [a, b, c, d]\njoint_topic: /elsewhere\npreset: 2-mode\n")
    model = tmp_path / "m.npz"
    result = ncd("train", walking_dir / "moore2015_s15_pre.csv", "-o", model, "--config", config, "--duration", 10,
                 "--joint-names", "left_hip", "left_knee", "right_hip", "right_knee", "--joint-topic", "/joint_states")
    assert result.returncode == 0, result.stderr
    assert json.loads(ncd("info", model, "--json").stdout)["joint_names"][0] == "left_hip"


def test_a_bag_whose_joints_have_other_names_is_refused_with_the_option_that_maps_them(walking_dir, dev_model_path,
                                                                                        tmp_path):
    from dataclasses import replace

    from ncd_ros.data.bag_io import write_recording_bag
    from ncd_ros.data.walking_csv import read_walking_table

    joints = read_walking_table(walking_dir / "moore2015_s15_post.csv").joints.between(0.0, 12.0)
    robot_names = ("hip_l", "knee_l", "hip_r", "knee_r")
    bag = write_recording_bag(replace(joints, joint_names=robot_names), tmp_path / "robot")
    refused = ncd("evaluate", bag, "--model", dev_model_path)
    assert_one_line_exit_2(refused, "names present: hip_l, knee_l, hip_r, knee_r",
                           "take them with --joint-names, in the model's order")
    mapped = ncd("evaluate", bag, "--model", dev_model_path, "--joint-names", *robot_names)
    assert mapped.returncode == 0, mapped.stderr
    assert "no contact truth to score against" in mapped.stdout


def test_train_says_when_the_joint_names_allow_no_per_leg_channel(walking_dir, tmp_path):
    """Joint names that do not say the leg gave a model over all joints alone, silently."""
    from dataclasses import replace

    from ncd_ros.data.bag_io import write_recording_bag
    from ncd_ros.data.walking_csv import read_walking_table

    joints = read_walking_table(walking_dir / "moore2015_s15_pre.csv").joints.between(5.0, 25.0)
    said = {}
    for names in (("j1", "j2", "j3", "j4"), ("hip_l", "knee_l", "hip_r", "knee_r")):
        bag = write_recording_bag(replace(joints, joint_names=names), tmp_path / names[0])
        trained = ncd("train", bag, "-o", tmp_path / f"{names[0]}.npz", "--joint-names", *names, "--quiet")
        assert trained.returncode == 0, trained.stderr
        said[names[0]] = trained.stderr
    assert "no per-leg channel was searched, only one over all joints: joint j1, j2, j3, j4 does not say its leg" \
        in said["j1"]
    assert "no per-leg channel" not in said["hip_l"]
    assert "name=left, joints=hip_l knee_l" in ncd("info", tmp_path / "hip_l.npz").stdout


def test_evaluate_warns_of_a_joint_whose_sign_or_zero_is_not_the_trainings(walking_dir, dev_model, dev_model_path,
                                                                          tmp_path):
    """A knee encoder of the opposite sign gave 100 % missed events on one leg and no hint; the drift the offset
    tracker removes by the end (the node's diagnostics report it too) names the joint."""
    from dataclasses import replace

    from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv

    table = read_walking_table(walking_dir / "moore2015_s15_post.csv")
    positions = table.joints.positions.copy()
    positions[:, table.joints.joint_names.index("left_knee")] *= -1
    flipped = tmp_path / "flipped.csv"
    write_walking_csv(WalkingTable(flipped, replace(table.joints, positions=positions, velocities=None), table.force,
                                   None), flipped)
    warned = ncd("evaluate", flipped, "--model", dev_model_path, "--json")
    assert warned.returncode == 0, warned.stderr
    drift = json.loads(warned.stdout)["offset_drift_deg"]
    assert drift["left_knee"] < -30 and all(abs(drift[name]) < 15 for name in drift if name != "left_knee")
    drifted = [line for line in warned.stderr.splitlines() if "joint offsets drifted" in line]
    assert len(drifted) == 1 and "left_knee -" in drifted[0] and "right_knee" not in drifted[0], warned.stderr
    assert "check those joints' sign and zero" in drifted[0]
    # the left leg's events mostly missed: the other warning, with the joint order to check
    wrong = [line for line in warned.stderr.splitlines() if "a model this far off" in line]
    assert len(wrong) == 1 and "left_heel_strike" in wrong[0] and "right_heel_strike" not in wrong[0], warned.stderr
    clean = ncd("evaluate", walking_dir / "moore2015_s15_post.csv", "--model", dev_model_path)
    assert clean.returncode == 0 and "drifted" not in clean.stderr, clean.stderr
    untracked = tmp_path / "untracked.npz"  # a model that tracks no offsets has no drift to report, not a 0
    replace(dev_model, offset_time_constant_s=0.0).save(untracked)
    blind = ncd("evaluate", flipped, "--model", untracked, "--json")
    assert blind.returncode == 0 and json.loads(blind.stdout)["offset_drift_deg"] is None, blind.stderr


def test_a_config_reads_exponent_notation_as_numbers(tmp_path):
    """`ridge: 1e-6` was the string '1e-6' to PyYAML (YAML 1.1 wants 1.0e-6) and refused as "must be a number"."""
    from ncd_ros.cli.gait import _config

    config = tmp_path / "train.yaml"
    config.write_text("ridge: 1e-6\nwindows_s: [5e-2, .1E+1]\ntolerance_s: 1.5e-1\nrandom_state: 3\n")
    assert _config(str(config)) == {"ridge": 1e-6, "windows_s": [0.05, 1.0], "tolerance_s": 0.15, "random_state": 3}


@pytest.mark.parametrize(("text", "refusal"), [
    ("1: 2\n", "must be a mapping of parameter names"),  # sorting the unknown keys raised a TypeError
    ("ridge: " + "[" * 5000 + "]" * 5000 + "\n", "nested thousands of levels deep"),  # a RecursionError
    ('bases: ["trig:1e308"]\n', "bases must be a list of basis specs")])  # NaN lifts, then scikit-learn's error
def test_a_config_that_is_no_flat_mapping_of_sane_values_is_refused_in_one_line(tmp_path, text, refusal):
    """Each ended `ncd train --config` in a traceback (exit 1), the deep one in 3000 lines of it."""
    from ncd_ros.cli.gait import _config
    from ncd_ros.errors import InputDataError
    from ncd_ros.gait.training import GaitNCD

    config = tmp_path / "bad.yaml"
    config.write_text(text)
    with pytest.raises(InputDataError, match=refusal):
        GaitNCD(**_config(str(config))).check_params()  # as `ncd train` checks a config


@pytest.mark.parametrize("key", ["windows_s", "joint_names"])
def test_a_yaml_alias_bomb_in_a_config_is_refused_in_a_short_line(tmp_path, key):
    """Nine lines of aliases are a list of 9**9 strings: the error message spelled all of it out before cutting it
    to 60 characters (45 s, 2.6 GB, then a MemoryError traceback)."""
    from ncd_ros.cli.gait import _config
    from ncd_ros.errors import InputDataError
    from ncd_ros.gait.training import GaitNCD

    levels = "abcdefghi"
    lines = [f"{key}:", f"  - &a [{', '.join(['x'] * 9)}]"]
    lines += [f"  - &{level} [{', '.join([f'*{below}'] * 9)}]" for below, level in itertools.pairwise(levels)]
    config = tmp_path / "bomb.yaml"
    config.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputDataError) as refused:
        GaitNCD(**_config(str(config))).check_params()  # as `ncd train` checks a config
    assert f"{key} must be a list of" in str(refused.value) and len(str(refused.value)) < 400
