from setuptools import find_packages, setup

package_name = "oal_control"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "tests"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="OAL project",
    maintainer_email="oal@example.org",
    description="Closed-loop obstacle-aided locomotion: perception of the posts (mocap and proprioception), "
                "the gait decision and the controller node",
    license="MIT",
    entry_points={
        "console_scripts": ["controller = oal_control.commands.controller_node:main"],
        "oal.command_packages": ["oal_control = oal_control.commands"],
    },
)
