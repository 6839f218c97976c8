"""ament_python package: installs with colcon in a Jazzy workspace and with pip into a virtual environment."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ncd_ros"
NODES = ["gait_phase_node", "slip_sim_node", "slip_mpc_node"]

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        # `ros2 run` only looks in <prefix>/lib/<package>; pip puts console scripts in bin/, so these
        # launchers make a pip install runnable by `ros2 run` too (under colcon they match the console scripts).
        (f"lib/{PACKAGE}", [f"launchers/{node}" for node in NODES]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="ncd_ros maintainers",
    maintainer_email="maintainers@ncd-ros.org",
    description="NCD gait-phase estimation (Koopman operators + HDBSCAN + SVM guard) for exoskeletons, ROS 2 Jazzy",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "ncd = ncd_ros.cli:main",
            *[f"{node} = ncd_ros.ros.{node}:main" for node in NODES],
        ],
    },
)
