import os
from glob import glob

from setuptools import find_packages, setup

package_name = "oal_description"
here = os.path.dirname(os.path.realpath(__file__))


def config_files() -> list[tuple[str, list[str]]]:
    """The project's shared config/ (one level up), installed into share/oal_description/config."""
    root = os.path.join(here, "..", "config")
    out: dict[str, list[str]] = {}
    # YAML configuration and JSON data (e.g. the controller's atlas, config/control/atlas.json)
    paths = [p for ext in ("yaml", "json")
             for p in glob(os.path.join(root, "**", f"*.{ext}"), recursive=True)]
    for path in sorted(paths):
        rel_dir = os.path.relpath(os.path.dirname(path), root)
        dest = os.path.normpath(os.path.join("share", package_name, "config", rel_dir))
        out.setdefault(dest, []).append(os.path.relpath(path, os.getcwd()))
    return sorted(out.items())


setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        *config_files(),
        # the URDF generated from config/robot.yaml (a test checks it is up to date)
        (
            "share/" + package_name + "/urdf",
            [os.path.relpath(os.path.join(here, "..", "config", "robot.urdf"))],
        ),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="OAL project",
    maintainer_email="oal@example.org",
    description="The robot description every package reads: robot.yaml and its loader, kinematic chain, "
                "shape modes, arenas",
    license="MIT",
    entry_points={
        "oal.command_packages": ["oal_description = oal_description.commands"],
    },
)
