"""The package's layers import one way, ROS stays in its layer, and no module imports itself round a cycle.

The rule, read off every ``import`` statement of the source (function-level and ``TYPE_CHECKING`` ones too):
a module may import its own subpackage and any layer below its own; layers on the same row are independent
of each other. The tests at the end add a forbidden import to the real source and show that the check fails.
"""

from __future__ import annotations

import ast
from pathlib import Path

from conftest import REPO

PACKAGE = "ncd_ros"
LAYERS: tuple[tuple[str, ...], ...] = (
    ("cli",),
    ("ros", "evaluation"),
    ("gait", "slip"),
    ("method",),
    ("data",),
    ("vocabulary", "errors"),
)
"""Top to bottom; each name is a subpackage (or top-level module) of ``ncd_ros``."""
RANK = {name: rank for rank, row in enumerate(LAYERS) for name in row}
ROS_ONLY = ("rclpy", "builtin_interfaces", "diagnostic_msgs", "geometry_msgs", "rcl_interfaces", "sensor_msgs",
            "std_msgs")
"""Distributions of ROS 2 itself: only the ``ros`` layer may import them (pure logic never loads ROS)."""


def package_sources(root: Path = REPO / PACKAGE) -> dict[str, str]:
    """``{module name: source}`` of every module of the package."""
    sources = {}
    for path in sorted(root.rglob("*.py")):
        parts = path.relative_to(root.parent).with_suffix("").parts
        name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
        sources[name] = path.read_text()
    return sources


def imported_modules(name: str, source: str, known: set[str]) -> set[str]:
    """Every module ``name`` imports: package modules resolved to the deepest known module, others by name."""
    found = set()
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            assert node.level == 0, f"{name}: relative import (the package uses absolute imports only)"
            base = node.module or ""
            for alias in node.names:
                candidate = f"{base}.{alias.name}"
                found.add(candidate if candidate in known else base)
    return found


def layer_of(module: str) -> str | None:
    parts = module.split(".")
    return parts[1] if parts[0] == PACKAGE and len(parts) > 1 else None


def import_graph(sources: dict[str, str]) -> dict[str, set[str]]:
    known = set(sources)
    return {name: imported_modules(name, source, known) for name, source in sources.items()}


def layer_violations(sources: dict[str, str]) -> list[str]:
    """One line per import that runs against the layers or loads ROS outside the ``ros`` layer."""
    problems = []
    for module, imports in sorted(import_graph(sources).items()):
        own = layer_of(module)
        if own is None:
            continue  # the package's own __init__ imports nothing of its layers
        for target in sorted(imports):
            if own != "ros" and target.split(".")[0] in ROS_ONLY:
                problems.append(f"{module} imports {target}: only ncd_ros.ros may import ROS")
            other = layer_of(target)
            if other is None or other == own:
                continue
            if other not in RANK or own not in RANK:
                problems.append(f"{module} imports {target}: {other if other not in RANK else own} is in no layer")
            elif RANK[other] <= RANK[own]:
                problems.append(f"{module} ({own}) imports {target} ({other}): against the layers")
    return problems


def import_cycles(sources: dict[str, str]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each a cycle of imports."""
    graph = {module: {t for t in targets if t in sources and t != module}
             for module, targets in import_graph(sources).items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    cycles = []

    def visit(module: str) -> None:
        index[module] = low[module] = len(index)
        stack.append(module)
        for target in graph[module]:
            if target not in index:
                visit(target)
                low[module] = min(low[module], low[target])
            elif target in stack:
                low[module] = min(low[module], index[target])
        if low[module] == index[module]:
            component = []
            while True:
                member = stack.pop()
                component.append(member)
                if member == module:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for module in sorted(graph):
        if module not in index:
            visit(module)
    return cycles


def test_every_import_runs_down_the_layers_and_ros_stays_in_its_layer():
    assert layer_violations(package_sources()) == []


def test_there_is_no_import_cycle():
    assert import_cycles(package_sources()) == []


def test_every_module_is_in_a_layer_and_the_top_holds_only_shared_vocabulary():
    sources = package_sources()
    layers = {layer_of(module) for module in sources} - {None}
    assert layers == set(RANK)
    top_level = {module for module in sources
                 if module.count(".") == 1 and not (REPO / PACKAGE / module.split(".")[1]).is_dir()}
    assert top_level == {"ncd_ros.vocabulary", "ncd_ros.errors"}


def _with_line(sources: dict[str, str], module: str, line: str) -> dict[str, str]:
    changed = dict(sources)
    changed[module] = sources[module] + f"\n{line}\n"
    return changed


def test_an_upward_import_fails_the_check():
    sources = package_sources()
    upward = _with_line(sources, "ncd_ros.data.recording", "from ncd_ros.gait.model import GaitModel")
    assert layer_violations(upward) == [
        "ncd_ros.data.recording (data) imports ncd_ros.gait.model (gait): against the layers"]
    lazy = _with_line(sources, "ncd_ros.method.ncd", "def f():\n    import ncd_ros.evaluation.plots")
    assert layer_violations(lazy) == [
        "ncd_ros.method.ncd (method) imports ncd_ros.evaluation.plots (evaluation): against the layers"]


def test_an_import_between_independent_layers_fails_the_check():
    sibling = _with_line(package_sources(), "ncd_ros.slip.learn", "from ncd_ros.gait.training import GaitNCD")
    assert layer_violations(sibling) == [
        "ncd_ros.slip.learn (slip) imports ncd_ros.gait.training (gait): against the layers"]


def test_rclpy_outside_the_ros_layer_fails_the_check():
    ros = _with_line(package_sources(), "ncd_ros.gait.estimator", "from sensor_msgs.msg import JointState")
    assert layer_violations(ros) == ["ncd_ros.gait.estimator imports sensor_msgs.msg: only ncd_ros.ros may import ROS"]


def test_an_import_cycle_inside_a_layer_is_found():
    cyclic = _with_line(package_sources(), "ncd_ros.method.basis", "from ncd_ros.method.ncd import NCD")
    assert import_cycles(cyclic) == [["ncd_ros.method.basis", "ncd_ros.method.ncd"]]
