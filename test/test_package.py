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
