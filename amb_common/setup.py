from setuptools import setup

package_name = "amb_common"

setup(
    name=package_name,
    version="0.1.0",
    packages=["amb_params", "amb_ros"],
    package_data={"amb_params": ["*.yaml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "PyYAML"],
    zip_safe=False,
    maintainer="AMB bench developers",
    maintainer_email="bench@example.invalid",
    description="What every package of the AMB rotor-drop bench shares: the parameters (amb_params: "
                "paper.yaml and its loader, no ROS) and the ROS helpers of all nodes (amb_ros).",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
)
