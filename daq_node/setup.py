from setuptools import setup

package_name = "daq_node"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, "amb_daq", "amb_daq.calibrate"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy", "PyYAML", "mcap", "rosbags", "zstandard", "matplotlib", "foxglove-sdk",
                      "scipy", "tqdm"],
    zip_safe=False,
    maintainer="AMB bench developers",
    maintainer_email="bench@example.invalid",
    description="DAQ of the AMB rotor-drop bench: instruments, NI-9215 emulation, rosbag2-compatible "
                "MCAP bags, bag repair and the post-analysis report.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "daq_node = daq_node.node:main",
            "foxglove_bridge = daq_node.foxglove_bridge:main",
            "amb-analyze = amb_daq.report:main",
            "amb-bag-repair = amb_daq.repair:main",
            "amb-calibrate = amb_daq.calibrate.cli:main",
        ],
    },
)
