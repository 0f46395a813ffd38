"""`amb-bench demo` end to end, as the user runs it (a short scenario: 0.25 s recorded after each
cut): two bags, decoded here with rosbags (a reader we did not write), and the report's figures
checked against the truth rows of those bags.

What is checked: the command exits 0 and names its two bags; each bag is one catcher's (its
custom data and the catcher the report names), holds exactly one power cut and the truth rows of
its whole window [t_cut - pre_trigger, t_cut + 0.25 s]; the report's summary.json has, for each
run, the cut time of the bag's power_cut event, the peak contact force and peak journal radius of
the left catcher bearing from those rows (plain numpy here, the definitions of docs/model.md §10), the
heat at 0.2 s, and the DDCB/SDCB ratio of the peak forces; the five figures are PNG files.
"""
from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

BIN = Path(sys.executable).parent
AFTER_DROP_S = 0.25
FIGURES = ("orbit.png", "contact_force.png", "speeds.png", "heat.png", "temperature.png")


def _decode(bag: Path):
    """(truth columns, power_cut event times, custom data) of a bag, through rosbags only."""
    rows, cols, cuts = [], None, []
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic in ("/amb/truth/signals", "/amb/events")]
        for conn, _, raw in r.messages(connections=conns):
            m = r.deserialize(raw, conn.msgtype)
            if conn.topic == "/amb/events":
                e = json.loads(m.data)
                if e["kind"] == "power_cut":
                    cuts.append(float(e["t"]))
            else:
                cols = m.layout.dim[1].label.split(",")
                rows.append(np.asarray(m.data).reshape(int(m.layout.dim[0].size), len(cols)))
    custom = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]["custom_data"]
    a = np.vstack(rows)
    return {c: a[:, i] for i, c in enumerate(cols)}, cuts, custom


def test_amb_bench_demo_end_to_end(tmp_path, domain):
    env = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1"}
    bags = tmp_path / "bags"
    run = subprocess.run([str(BIN / "amb-bench"), "demo", "--bags", str(bags), "--after-drop", str(AFTER_DROP_S),
                          "--timeout", "1500"], env=env, capture_output=True, text=True, timeout=3600, cwd=tmp_path)
    assert run.returncode == 0, (run.stdout[-3000:], run.stderr[-3000:])
    done = re.search(r"amb-bench demo: done: bags (\S+) and (\S+)", run.stdout)
    assert done, run.stdout[-3000:]
    paths = {"ddcb": Path(done.group(1)), "sdcb": Path(done.group(2))}
    report = paths["ddcb"] / f"report_vs_{paths['sdcb'].name}"
    summary = json.loads((report / "summary.json").read_text())
    runs = {r["catcher"]: r for r in summary["runs"]}
    assert set(runs) == {"ddcb", "sdcb"}
    for f in FIGURES:
        p = report / f
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10000, f
    peak = {}
    for cb, bag in paths.items():
        assert bag.parent == bags
        col, cuts, custom = _decode(bag)
        assert custom["catcher"] == cb and len(cuts) == 1, (custom, cuts)
        t_cut, t = cuts[0], col["t"]
        pre = float(custom["pre_trigger_s"])
        dt = float(np.median(np.diff(t)))
        assert t[0] <= t_cut - pre + dt and t[-1] >= t_cut + AFTER_DROP_S - dt, (t[0], t[-1], t_cut)
        assert np.all(np.diff(t) > 0) and np.max(np.diff(t)) < 1.5 * dt, "truth rows without a gap"
        s = runs[cb]["sim"]
        assert runs[cb]["t_cut_s"] == pytest.approx(t_cut, abs=1e-9)
        w = (t >= t_cut) & (t <= t_cut + 0.2)
        peak[cb] = float(col["left_normal_force"][w].max())
        assert peak[cb] > 0 and s["peak_contact_force_N"] == pytest.approx(peak[cb])
        after = t >= t_cut + 0.01
        assert s["peak_journal_radius_m"] == pytest.approx(
            float(np.hypot(col["left_journal_x"], col["left_journal_y"])[after].max()))
        for name in ("rub", "bearing"):
            e = col[f"left_{name}_heat"]
            assert s[f"{name}_heat_0_2s_J"] == pytest.approx(np.interp(t_cut + 0.2, t, e) - np.interp(t_cut, t, e))
    ratio = summary["comparison"]["ratios_sim"]["ratio_peak_contact_force"]
    assert ratio == pytest.approx(peak["ddcb"] / peak["sdcb"]) and math.isfinite(ratio)
