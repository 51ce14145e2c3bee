"""ament_python package maglev_vehicle (pip- and colcon-installable)."""
from glob import glob

from setuptools import find_packages, setup

package_name = "maglev_vehicle"

setup(
    name=package_name,
    version="0.1.0",
    description='Transrapid-like 2D heave-pitch multibody vehicle and the coarse physical magnet model.',
    license="Apache-2.0",
    packages=find_packages(exclude=["test", "tests"]),
    package_data={package_name: ["config/*.yaml", "config/*/*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob(package_name + "/config/*.yaml")),
        ("share/" + package_name + "/config/vehicles", glob(package_name + "/config/vehicles/*.yaml")),
    ],
    python_requires=">=3.10",
    install_requires=["maglev_sim>=0.1,<0.2", 'numpy>=1.26,<3', 'scipy>=1.11,<2', 'numba>=0.61,<0.69', 'PyYAML>=6.0,<7'],
    zip_safe=True,
    entry_points={
        "console_scripts": [
            'vehicle_node = maglev_vehicle.vehicle_node:main',
        ],
    },
)
