"""`ncd train`, `ncd evaluate --json --plot` and `ncd info` as a user runs them, and their one-line errors."""

import json

from conftest import REPO, ncd

from ncd_ros.vocabulary import DEFAULT_TOLERANCE_S


def test_train_evaluate_info_end_to_end(walking_dir, tmp_path):
    model = tmp_path / "model.npz"
    pre = walking_dir / "moore2015_s15_pre.csv"
    trained = ncd("train", pre, "-o", model, "--start", 5, "--duration", 20)
    assert trained.returncode == 0, trained.stderr
    assert "candidates" in trained.stdout and "left_heel_strike" in trained.stdout
    assert "cost" in trained.stderr  # the candidates with their scores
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


def test_train_says_when_no_truth_was_available(walking_dir, tmp_path):
    from ncd_ros.data.walking_csv import WalkingTable, read_walking_table, write_walking_csv

    table = read_walking_table(walking_dir / "moore2015_s15_pre.csv")
    blind = tmp_path / "blind.csv"
    write_walking_csv(WalkingTable(blind, table.joints, None, None), blind)
    trained = ncd("train", blind, "-o", tmp_path / "model.npz", "--start", 5, "--duration", 20)
    assert trained.returncode == 0, trained.stderr
    assert "no contact truth in the training window" in trained.stderr  # a warning, on stderr like the others
    assert "regularity of its switch cycle" in trained.stderr and "cycle cost" in trained.stdout
