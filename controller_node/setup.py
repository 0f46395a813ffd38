from setuptools import setup

package_name = "controller_node"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, "amb_control"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools", "numpy", "numba", "scipy", "PyYAML"],
    zip_safe=False,
    maintainer="AMB bench developers",
    maintainer_email="bench@example.invalid",
    description="AMB controller of the bench: the controller library (amb_control: discrete PID, "
                "amplifier, power relay), the controller core and its services (/amb/fail, /amb/restore) "
                "and the node on the hardware-in-the-loop topics.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "controller_node = controller_node.node:main",
        ],
    },
)
