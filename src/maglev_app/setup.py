"""ament_python package maglev_app (pip- and colcon-installable)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "maglev_app"
config = []

setup(
    name=package_name,
    version="0.2.0",
    description=(
        "The maglev command line: runs in every mode and layout, topic and bag tools, "
        "sweeps, studies and figures."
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
        "maglev_params>=0.2,<0.3",
        "maglev_guideway>=0.2,<0.3",
        "maglev_vehicle>=0.2,<0.3",
        "maglev_cosim>=0.2,<0.3",
        "maglev_runtime>=0.2,<0.3",
        "maglev_nodes>=0.2,<0.3",
        "numpy>=1.26,<3",
        "PyYAML>=6.0,<7",
        "matplotlib>=3.8,<4",
        # maglev foxglove: the Foxglove WebSocket server (0.x: its API moves between minors)
        "foxglove-sdk>=0.30,<0.31",
        # a forked node process shows its own command line (maglev_app.fork_start)
        "setproctitle>=1.3,<2",
    ],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    entry_points={
        "console_scripts": [
            "maglev = maglev_app.cli.main:main",
        ],
    },
)
