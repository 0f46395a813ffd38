"""colcon test for controller_node: the package is well-formed and stands on amb_common alone.

The controller core closing the loop on the plant is tested in sim_node/test (sim_node depends on
this package, not the other way round). These run without DDS.
"""
import xml.etree.ElementTree as ET
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent


def test_package_xml_is_format_3_ament_python():
    root = ET.parse(HERE / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "controller_node"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "amb_common", "std_msgs", "std_srvs"} <= deps
    assert "sim_node" not in deps, "sim_node depends on controller_node: a dependency back would be a cycle"
    assert (HERE / "resource" / "controller_node").exists()


def test_node_module_imports():
    from controller_node import node
    assert callable(node.main)
