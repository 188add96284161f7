from glob import glob

from setuptools import find_packages, setup

package_name = "poulbot_audio"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="PoulBot arena developers",
    maintainer_email="poulbot@example.org",
    description="Microphone-array capture and recording, chick call detection, localisation and fusion.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "audio_capture=poulbot_audio.capture_node:main",
            "call_detector=poulbot_audio.call_detector_node:main",
            "sim_audio=poulbot_audio.sim_audio_node:main",
        ],
    },
)
