"""The package layout that colcon, ament and `ros2 run` rely on."""

import xml.etree.ElementTree as ET

from conftest import REPO


def test_package_xml_is_format_3_ament_python_with_a_parseable_maintainer():
    root = ET.parse(REPO / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "ncd_ros"
    assert root.find("export/build_type").text == "ament_python"
    email = root.find("maintainer").get("email")
    assert "@" in email and "." in email.split("@")[1]


def test_every_node_module_has_a_ros2_run_launcher_and_the_launchers_are_executable():
    nodes = {p.stem for p in (REPO / "ncd_ros" / "ros").glob("*_node.py")}
    launchers = {p.name for p in (REPO / "launchers").iterdir() if not p.name.startswith("_")}
    assert nodes <= launchers
    for name in launchers:
        assert (REPO / "launchers" / name).resolve().stat().st_mode & 0o111


# Third-party imports of the package -> (requirements.txt name, package.xml key). ROS message packages are ROS keys.
DECLARED = {
    "apsw": ("apsw", "python3-apsw-pip"), "hdbscan": ("hdbscan", "python3-hdbscan-pip"),
    "hmmlearn": ("hmmlearn", "python3-hmmlearn-pip"), "lz4": ("lz4", "python3-lz4-pip"),
    "matplotlib": ("matplotlib", "python3-matplotlib"), "mcap": ("mcap", "python3-mcap-pip"),
    "numpy": ("numpy", "python3-numpy"), "rosbags": ("rosbags", "python3-rosbags-pip"),
    "scipy": ("scipy", "python3-scipy"), "sklearn": ("scikit-learn", "python3-sklearn"),
    "threadpoolctl": ("threadpoolctl", "python3-threadpoolctl-pip"), "yaml": ("PyYAML", "python3-yaml"),
    "zstandard": ("zstandard", "python3-zstandard-pip"),
    **{ros: (f"ros-jazzy-{ros.replace('_', '-')}", ros) for ros in
       ("rclpy", "std_msgs", "sensor_msgs", "diagnostic_msgs", "rcl_interfaces", "builtin_interfaces")},
}
# Declared without an import: needed at run time by what the package starts, not by a Python import.
RUNTIME_ONLY = {"geometry_msgs": "the bag player publishes WrenchStamped, whose type support it loads",
                "ament_index_python": "`ros2 run` finds the package's launchers through it"}


def test_dependencies_declared_are_the_dependencies_used():
    import ast
    import sys

    imported = set()
    for path in (REPO / "ncd_ros").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {alias.name.split(".")[0] for alias in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    third_party = {name for name in imported if name not in sys.stdlib_module_names and name != "ncd_ros"}
    assert third_party - set(DECLARED) == set(), "imported but not declared"
    root = ET.parse(REPO / "package.xml").getroot()
    exec_depends = {element.text for element in root.iter("exec_depend")}
    assert {DECLARED[name][1] for name in third_party} | set(RUNTIME_ONLY) == exec_depends
    pinned = {line.split("==")[0].lower() for line in (REPO / "requirements.txt").read_text().splitlines()
              if "==" in line}
    missing = [DECLARED[name][0] for name in third_party if DECLARED[name][0].lower() not in pinned]
    assert missing == []


def _pins(name: str) -> dict[str, str]:
    lines = (REPO / name).read_text().splitlines()
    return dict(line.lower().split("==") for line in lines if "==" in line and not line.startswith("#"))


def test_the_robot_pins_hold_every_non_ros_import_at_the_pins_of_the_tested_set_but_numpy():
    """On a robot the ROS packages come from the ROS install and numpy stays at Ubuntu's 1.26.4 (ROS's message code
    is built against numpy 1): every other package there is the version the suite runs with."""
    robot, tested = _pins("requirements-robot.txt"), _pins("requirements.txt")
    needed = {requirement.lower() for requirement, key in DECLARED.values() if not requirement.startswith("ros-")}
    assert needed <= set(robot) and not any(name.startswith("ros-") for name in robot)
    assert robot.pop("numpy") == "1.26.4"
    assert {name: tested.get(name) for name in robot} == robot
