from setuptools import find_packages, setup

package_name = "oal_sim"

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
    description="The simulated body among posts: contacts, complementarity solver, world, study and the mock "
                "world",
    license="MIT",
    entry_points={
        "console_scripts": [
            "mock_world = oal_sim.commands.mock_world:main",
        ],
        "oal.command_packages": ["oal_sim = oal_sim.commands"],
        "oal.predictors": ["quasistatic = oal_sim.lookahead:make_predictor"],
    },
)
