"""ament_python package maglev_guideway (pip- and colcon-installable)."""

from glob import glob

from setuptools import find_packages, setup

package_name = "maglev_guideway"
config = ["config/*.yaml"]

setup(
    name=package_name,
    version="0.2.0",
    description=(
        "Elastic guideway of infinite length: Euler-Bernoulli beams, modal reduction, "
        "Hermite interpolation, equivalent nodal loads, moving system boundaries."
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
        "maglev_params>=0.2,<0.3",
        "numpy>=1.26,<3",
        "scipy>=1.11,<2",
        "numba>=0.61,<0.69",
        "PyYAML>=6.0,<7",
    ],
    extras_require={"test": ["pytest"]},
    zip_safe=True,
    entry_points={
        "console_scripts": [],
    },
)
