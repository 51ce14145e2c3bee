"""ament_python package maglev_sim (pip- and colcon-installable)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "maglev_sim"

setup(
    name=package_name,
    version="0.1.0",
    description='Runtime and bringup: maglev CLI, bus (zenoh/rmw_zenoh wire format, in-process, rclpy), sim clock, lock-step scheduler, MCAP recording, replay.',
    license="Apache-2.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={package_name: ["config/*.yaml", "config/*.json5", "config/*/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob(package_name + "/config/*.yaml") + glob(package_name + "/config/*.json5")),
        ("share/" + package_name + "/config/scenarios", glob(package_name + "/config/scenarios/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=['numpy>=1.26,<3', 'PyYAML>=6.0,<7', 'eclipse-zenoh>=1.10,<1.11', 'rosbags>=0.11,<0.12', 'mcap>=1.2,<2', 'matplotlib>=3.8,<4'],
    zip_safe=True,
    entry_points={
        "console_scripts": [
            'maglev = maglev_sim.cli:main',
            'sim_clock = maglev_sim.sim_clock_node:main',
        ],
    },
)
