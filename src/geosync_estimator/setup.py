"""ament_python set-up of geosync_estimator.

Used by colcon in a ROS 2 install and by ``pip install -e`` in the geosync venv.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "geosync_estimator"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="geosync developers",
    maintainer_email="geosync@example.com",
    description=f"{PACKAGE}: see package.xml",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "estimator_node = geosync_estimator.estimator_node:main",
            "association_node = geosync_estimator.association_node:main",
        ],
        "geosync.commands": [
            "fit = geosync_estimator.cli_fit:register",
            "residuals = geosync_estimator.cli_residuals:register",
            "import = geosync_estimator.cli_import:register",
        ],
        "geosync.studies": [
            "estimation = geosync_estimator.cli_study:add_study",
        ],
    },
)
