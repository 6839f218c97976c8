"""The README's checked commands resolve (the cheap half of scripts/check_readme.py; the script runs them too)."""

import importlib.util
import sys

from conftest import REPO

spec = importlib.util.spec_from_file_location("check_readme", REPO / "scripts" / "check_readme.py")
check_readme = importlib.util.module_from_spec(spec)
sys.modules["check_readme"] = check_readme  # dataclasses look their module up there
spec.loader.exec_module(check_readme)

GOOD = """## Quick start
<!-- readme-check: exit=0 no-shared-exit=2 -->
```sh
OUT=$(mktemp -d)
.venv/bin/ncd train $OUT/pre -o $OUT/pre.npz --start 5   # a comment
make test
```
"""


def problems(text: str) -> list[str]:
    blocks, unchecked = check_readme.parse_readme(text)
    return unchecked + check_readme.static_problems(blocks)


def test_every_checked_readme_command_resolves_and_every_quick_start_block_is_checked():
    blocks, unchecked = check_readme.parse_readme((REPO / "README.md").read_text())
    assert unchecked == []
    assert check_readme.static_problems(blocks) == []
    commands = [command for block in blocks for command in block.commands]
    assert "make demo" in " ".join(commands) and "make test" in " ".join(commands)


def test_a_block_is_parsed_with_its_documented_exit_codes():
    (block,), unchecked = check_readme.parse_readme(GOOD)
    assert unchecked == []
    assert (block.exit_code, block.no_shared_exit_code) == (0, 2)
    assert block.commands == ["OUT=$(mktemp -d)",
                              ".venv/bin/ncd train $OUT/pre -o $OUT/pre.npz --start 5   # a comment", "make test"]
    assert problems(GOOD) == []


def test_a_wrong_option_an_unknown_target_or_an_unchecked_block_is_reported():
    assert len(problems(GOOD.replace("--start 5", "--begin 5"))) == 1
    assert problems(GOOD.replace("make test", "make tests"))[0].endswith("no Makefile target tests")
    assert problems(GOOD.replace("<!-- readme-check: exit=0 no-shared-exit=2 -->\n", ""))[0].endswith(
        "has no readme-check marker")
    assert "not a make target" in problems(GOOD.replace("make test", "rm -rf /tmp/x"))[0]


NODE = """## The node
<!-- readme-check: runs-for=15 -->
```sh
.venv/bin/gait_phase_node --ros-args --params-file config/gait_phase.yaml -p model_path:=$PWD/m.npz &
```
"""


def test_a_node_block_must_keep_running_and_name_declared_parameters():
    (block,), _ = check_readme.parse_readme(NODE)
    assert block.runs_for_s == 15.0
    assert problems(NODE) == []
    assert problems(NODE.replace("model_path:=", "model:="))[0].endswith("declares no parameter model")
    assert problems(NODE.replace("config/gait_phase.yaml", "config/none.yaml"))[0].endswith(
        "no parameter file config/none.yaml")
