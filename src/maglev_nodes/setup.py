"""ament_python package maglev_nodes (pip- and colcon-installable)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "maglev_nodes"
config = []

setup(
    name=package_name,
    version="0.2.0",
    description=(
        "ROS 2 nodes of the co-simulation: guideway_node, vehicle_node, controller_node "
        "and sim_clock, each wiring one core to topics, and node_container, which hosts "
        "several of them in one process."
    ),
    license="Apache-2.0",
    packages=find_packages(exclude=["test", "test.*"]),
    package_data={package_name: config},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ]
    + [
        (
            "share/" + package_name + "/" + pattern.rsplit("/", 1)[0],
            glob(package_name + "/" + pattern),
        )
        for pattern in config
    ],
    python_requires=">=3.10",
    install_requires=[
        "maglev_interfaces>=0.2,<0.3",
        "maglev_guideway>=0.2,<0.3",
        "maglev_control>=0.2,<0.3",
        "maglev_cosim>=0.2,<0.3",
        "maglev_runtime>=0.2,<0.3",
        "numpy>=1.26,<3",
    ],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "guideway_node = maglev_nodes.guideway_node:main",
            "vehicle_node = maglev_nodes.vehicle_node:main",
            "controller_node = maglev_nodes.controller_node:main",
            "sim_clock = maglev_nodes.sim_clock_node:main",
            "node_container = maglev_nodes.node_container:main",
        ],
    },
)
