"""Write docs/foxglove/bench_layout.json: the Foxglove layout of a drop, live or from a bag.

    .venv/bin/python docs/foxglove/make_layout.py            # (re)write the layout
    .venv/bin/python docs/foxglove/make_layout.py --check    # exit 1 if the file is out of date

Built with foxglove-sdk's layout types (``foxglove.layouts``), so the file has the app's own
layout format. Panels name only the topics a bag of the bench holds and the live view
(foxglove_bridge) serves, with the same ROS 2 types; the two user scripts (``scripts/*.ts``)
turn the truth batches into journal orbits and the events into a list, in the app. The
clearance circle's radius is a layout variable, ``clearance_um`` = R_b - R_r of
amb_common/amb_params/paper.yaml (eq. 11 of the paper), so the file follows the one parameter file.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import foxglove.layouts as fl

from amb_daq.session import OUTPUT_TOPICS
from amb_plant import load_parameters

HERE = Path(__file__).resolve().parent
LAYOUT_FILE = HERE / "bench_layout.json"
SCRIPTS = HERE / "scripts"
ORBIT = "/foxglove_script/amb_orbit"
EVENTS = "/foxglove_script/amb_event_list"
ORBIT_WINDOW_MS = 20.0
JOINTS = ("rotor", "left inner race", "left intermediate race", "right inner race", "right intermediate race")


def _orbit_plot(cb: str, clearance_um: float) -> fl.PlotPanel:
    return fl.PlotPanel(title=f"journal orbit, {cb} catcher bearing (um)", config=fl.PlotConfig(
        x_axis_val="custom", time_range="latest", axis_scales_mode="lockedScales",
        x_axis_path=fl.PlotXAxisPath(value=f"{ORBIT}.{cb}_x_um[:]"),
        x_axis_label="x (um, housing)", y_axis_label="y (um)", legend_display="floating",
        paths=[
            fl.PlotSeries(value=f"{ORBIT}.{cb}_y_um[:]", x_value_path=f"{ORBIT}.{cb}_x_um[:]", time_range="latest",
                          label=f"journal centre, last {ORBIT_WINDOW_MS:g} ms", show_line=True, line_size=1),
            fl.PlotSeries(value=f"{ORBIT}.circle_y_um[:]", x_value_path=f"{ORBIT}.circle_x_um[:]",
                          time_range="latest", label=f"clearance {clearance_um:g} um", color="#d62728",
                          show_line=True, line_style="dashed", line_size=1),
        ]))


def _time_plot(title, y_label, series) -> fl.PlotPanel:
    return fl.PlotPanel(title=title, config=fl.PlotConfig(
        x_axis_val="timestamp", y_axis_label=y_label, legend_display="floating", show_legend=True,
        paths=[fl.PlotSeries(value=v, label=label, **extra) for v, label, extra in series]))


def _button(service, text, color, tooltip) -> fl.ServiceCallPanel:
    return fl.ServiceCallPanel(title=service, config=fl.ServiceCallConfig(
        service_name=service, request_payload="{}", button_text=text, button_color=color, button_tooltip=tooltip,
        editing_mode=False, timeout_seconds=120, layout="vertical"))


def build_layout(clearance_um: float) -> fl.Layout:
    orbit_row = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=1, content=_orbit_plot("left", clearance_um)),
        fl.SplitItem(proportion=1, content=_orbit_plot("right", clearance_um)),
        fl.SplitItem(proportion=1.3, content=fl.TablePanel(
            title="events (/amb/events)", config=fl.TableConfig(topic_path=f"{EVENTS}.events"))),
    ])
    forces = _time_plot("contact force on the journal (N, housing x/y)", "N", [
        (f"/amb/truth/contact_{cb}.wrench.force.{ax}", f"{cb} F{ax}", {}) for cb in ("left", "right")
        for ax in ("x", "y")])
    speeds = _time_plot("speeds (rad/s)", "rad/s", [
        *[(f"/amb/truth/joint_states.velocity[{i}]", name, {}) for i, name in enumerate(JOINTS)],
        ("/daq/speed.velocity[0]", "rotor, stripe sensor (DAQ)", {"line_style": "dashed"}),
    ])
    temperatures = _time_plot("inner-race temperature, IR thermometer (degC)", "degC", [
        (f"{topic}.temperature", topic.rsplit("/", 1)[1].replace("_", " "), {}) for topic in OUTPUT_TOPICS
        if topic.startswith("/daq/temperature/")])
    signals_row = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(content=forces), fl.SplitItem(content=speeds), fl.SplitItem(content=temperatures)])
    buttons = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(content=_button("/amb/fail", "Fail: cut AMB power", "#d62728",
                                     "cut the amplifier power at the next lowest orbit point (the drop)")),
        fl.SplitItem(content=_button("/amb/restore", "Restore: re-levitate", "#2ca02c",
                                     "power the magnets again; answers once levitated")),
        fl.SplitItem(content=_button("/daq/start_recording", "Start recording", "#1f77b4",
                                     "open a bag now (with the pre-trigger window)")),
        fl.SplitItem(content=_button("/daq/stop_recording", "Stop recording", "#7f7f7f", "close the open bag")),
    ])
    status_row = fl.SplitContainer(direction="row", items=[
        fl.SplitItem(proportion=2, content=buttons),
        fl.SplitItem(proportion=1, content=fl.DiagnosticsDetailPanel(
            title="recorder state (daq_node)", config=fl.DiagnosticsDetailConfig(
                topic_to_render="/diagnostics", selected_hardware_id="ni9215x3",
                selected_name="daq_node: recorder"))),
        fl.SplitItem(proportion=1, content=fl.DiagnosticsSummaryPanel(
            title="bench diagnostics", config=fl.DiagnosticsSummaryConfig(topic_to_render="/diagnostics"))),
    ])
    return fl.Layout(
        variables={"clearance_um": clearance_um, "orbit_window_ms": ORBIT_WINDOW_MS},
        user_scripts={
            "amb_orbit": fl.UserScript(name="amb orbit", source_code=(SCRIPTS / "orbit.ts").read_text()),
            "amb_events": fl.UserScript(name="amb events", source_code=(SCRIPTS / "events.ts").read_text()),
        },
        content=fl.SplitContainer(direction="column", items=[
            fl.SplitItem(proportion=1.4, content=orbit_row),
            fl.SplitItem(proportion=1, content=signals_row),
            fl.SplitItem(proportion=0.6, content=status_row),
        ]))


def layout_text(params=None) -> str:
    """The layout file's text for the given physics parameters (default: paper.yaml)."""
    params = params or load_parameters()
    clearance_um = round(params.radial_clearance * 1e6, 6)
    return json.dumps(json.loads(build_layout(clearance_um).to_json()), indent=2) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 if the layout file is not up to date")
    args = ap.parse_args(argv)
    text = layout_text()
    if args.check:
        if not LAYOUT_FILE.exists() or LAYOUT_FILE.read_text() != text:
            print(f"{LAYOUT_FILE} is out of date: run python docs/foxglove/make_layout.py", file=sys.stderr)
            return 1
        return 0
    LAYOUT_FILE.write_text(text)
    print(f"wrote {LAYOUT_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
