from glob import glob

from setuptools import find_packages, setup

package_name = "poulbot_monitor"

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
    description="Remote monitoring: SwisTrack-compatible NMEA stream, web monitor, loggers.",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "group_logger=poulbot_monitor.group_logger_node:main",
            "swistrack_server=poulbot_monitor.swistrack_server_node:main",
            "web_monitor=poulbot_monitor.web_monitor_node:main",
        ],
    },
)
