from glob import glob

from setuptools import find_packages, setup

package_name = "poulbot_behavior"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/config/experiments", glob("config/experiments/*.yaml")),
        # The robot's program (AESL, for asebahttp / asebamassloader / Aseba Studio) and its sources.
        ("share/" + package_name + "/aseba", glob("aseba/*.aesl") + glob("aseba/*.aseba")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="PoulBot arena developers",
    maintainer_email="poulbot@example.org",
    description="Behaviour-based control of the PoulBot and the robot bridge (ASEBA over serial).",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "behavior=poulbot_behavior.behavior_node:main",
            "robot_bridge=poulbot_behavior.robot_bridge_node:main",
        ],
    },
)
