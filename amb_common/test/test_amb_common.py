"""colcon test for amb_common: the package is well-formed and the loader finds the paper's file."""
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent.parent


def test_package_xml_is_format_3_ament_python_and_depends_on_no_bench_package():
    root = ET.parse(HERE / "package.xml").getroot()
    assert root.tag == "package" and root.get("format") == "3"
    assert root.findtext("name") == "amb_common"
    assert root.find("export/build_type").text == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert not deps & {"controller_node", "sim_node", "daq_node"}, "the base of the dependency graph"
    assert (HERE / "resource" / "amb_common").exists()


def test_default_parameters_are_the_papers_table_values_in_si():
    """paper.yaml ships beside the loader; Table 1/2 values converted once (mm -> m, cm^2 -> m^2)."""
    from amb_params import DEFAULT_PARAMETERS_FILE, load_parameters
    from amb_params.magnet import current_gain

    assert DEFAULT_PARAMETERS_FILE.name == "paper.yaml" and DEFAULT_PARAMETERS_FILE.exists()
    p = load_parameters()
    assert p.rotor.mass == 2.14                                  # m_r, Table 2 (kg)
    assert p.amb.air_gap == pytest.approx(0.25e-3, rel=1e-12)    # x0 = 0.25 mm, section 2
    # k_i = mu0 A N^2 I0 / x0^2 = 1.2566e-6 * 1.96e-4 * 130^2 * 1 / (0.25e-3)^2 = 66.6 N/A (docs/model.md §3)
    assert current_gain(p.amb) == pytest.approx(66.6, rel=1e-3)
