from glob import glob

from setuptools import setup

package_name = "sim_node"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name, "amb_plant", "amb_plant.elements", "amb_plant.model", "amb_plant.integrate",
              "amb_plant.campaign"],
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + package_name + "/launch", glob("launch/*.py")),
    ],
    install_requires=["setuptools", "numpy", "numba", "PyYAML", "tqdm", "scipy", "matplotlib", "dask", "distributed",
                      "pyarrow", "SALib"],
    zip_safe=False,
    maintainer="AMB bench developers",
    maintainer_email="bench@example.invalid",
    description="Plant of the AMB rotor-drop bench: rotor, AMBs, catcher bearings (amb_plant), "
                "the ROS 2 sim_node (with the embedded controller placement) and amb-bench.",
    license="Apache-2.0",
    extras_require={"test": ["pytest"]},
    entry_points={
        "console_scripts": [
            "amb-drop = amb_plant.cli:main",
            "amb-campaign = amb_plant.campaign.cli:main",
            "amb-qualify = amb_plant.qualify_cli:main",
            "sim_node = sim_node.sim:main",
            "amb-bench = sim_node.bringup:main",
        ],
    },
)
