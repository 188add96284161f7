from glob import glob

from setuptools import find_packages, setup

package_name = "poulbot_vision"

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
    description="Camera node, calibration, robot and chick detection, video recording.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "camera=poulbot_vision.camera_node:main",
            "detector=poulbot_vision.detector_node:main",
            "image_compressor=poulbot_vision.image_compressor_node:main",
            "video_recorder=poulbot_vision.video_recorder_node:main",
        ],
    },
)
