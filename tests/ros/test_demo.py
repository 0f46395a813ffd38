"""`amb-bench demo` end to end, as the user runs it (a short scenario: 0.25 s recorded after each
cut): the DDCB and SDCB benches side by side, each on its own ROS domain (both from the test's
locked pool), two bags decoded here with rosbags (a reader we did not write), the report's figures
checked against the truth rows of those bags. Bad domain values are refused before any work.

One run serves what were two tests (test_demo.py and test_demo_side_by_side.py, 101 s + 48 s on
CI; both ran the side-by-side demo): every check of both is made on it.

What is checked: the command exits 0, says it runs the benches side by side on the two domains
and names its two bags, under --bags, one per catcher; each bag reads back with the counts of its
metadata, its trigger is the power cut, it is one catcher's (its custom data and the catcher the
report names), holds exactly one power cut, the truth rows of its whole window [t_cut -
pre_trigger, t_cut + 0.25 s] without a gap and every control sample k of that window once in its
truth rows and in its loop rows; amb-analyze ran once, on the pair; the report's summary.json has,
for each run, the cut time of the bag's power_cut event, the peak contact force and peak journal
radius of the left catcher bearing from those rows (plain numpy here, the definitions of
docs/model.md §10), the heat at 0.2 s, and the DDCB/SDCB ratio of the peak forces; the five figures
are PNG files.

The recorder's pre-trigger window is 5 ms and its arrival slack 20 ms (daq_node's defaults 0.05 s
and 0.1 s; --set, as a user may): the report's figures use the rows from the cut on (the heat is
interpolated at t_cut, the radius from t_cut + 10 ms), which the window still holds with 500
samples to spare, and a late sample or event past the 20 ms would show as a missing one in the
window checks, which get stricter, not looser. The side-by-side run with the default SDCB domain
(ROS_DOMAIN_ID + 1, not a domain of the pool) is checked on demo_domains, without a bench.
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

from _graph import Domain

sys.path.insert(0, str(Path(__file__).parents[1] / "faults"))     # the bag readers of the fault tests
from _faults import metadata_counts, read_bag_raw, window_coverage  # noqa: E402

BIN = Path(sys.executable).parent
BRINGUP = [sys.executable, "-m", "sim_node.bringup"]
AFTER_DROP_S = 0.25
PRE, SLACK = 0.005, 0.02                    # s of sim time: the recorder's pre-trigger window and arrival slack
RATE = 1e5                                  # Hz, the bench's control sample rate (config/bench.yaml)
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


@pytest.fixture()
def second_domain():
    d = Domain()
    yield d
    d.release()


def test_amb_bench_demo_end_to_end_side_by_side_on_two_domains(tmp_path, domain, second_domain):
    env = {**os.environ, **domain.env(), "PYTHONUNBUFFERED": "1"}
    bags = tmp_path / "bags"
    run = subprocess.run([str(BIN / "amb-bench"), "demo", "--bags", str(bags), "--after-drop", str(AFTER_DROP_S),
                          "--timeout", "1500", "--sdcb-domain", str(second_domain.id),
                          "--set", f"daq_node.pre_trigger_s={PRE}", "--set", f"daq_node.arrival_slack_s={SLACK}"],
                         env=env, capture_output=True, text=True, timeout=3600, cwd=tmp_path)
    assert run.returncode == 0, (run.stdout[-3000:], run.stderr[-3000:])
    assert f"side by side on ROS_DOMAIN_ID {domain.id} (DDCB) and {second_domain.id} (SDCB)" in run.stdout
    done = re.search(r"amb-bench demo: done: bags (\S+) and (\S+)", run.stdout)
    assert done, run.stdout[-3000:]
    paths = {"ddcb": Path(done.group(1)), "sdcb": Path(done.group(2))}
    # amb-analyze ran on the pair (its comparison names both runs)
    assert run.stdout.count("amb_daq.report") == 1 and "--compare" in run.stdout
    report = paths["ddcb"] / f"report_vs_{paths['sdcb'].name}"
    summary = json.loads((report / "summary.json").read_text())
    runs = {r["catcher"]: r for r in summary["runs"]}
    assert set(runs) == {"ddcb", "sdcb"}
    for f in FIGURES:
        p = report / f
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10000, f
    peak = {}
    for cb, bag in paths.items():
        assert bag.parent == bags and bag.parent == bags.resolve() and cb in bag.name, bag
        # the bag as recorded: counts of its metadata, its trigger, every sample of its window
        msgs, meta = read_bag_raw(bag)
        assert {t: len(v) for t, v in msgs.items()} == {t: n for t, n in metadata_counts(meta).items() if n}
        assert meta["custom_data"]["trigger"] == "power_cut"
        problems = window_coverage(msgs, float(meta["custom_data"]["trigger_time"]), PRE, AFTER_DROP_S, RATE)
        assert not problems, f"{cb}: " + "\n".join(problems)
        del msgs
        # the report's figures from the bag's truth rows
        col, cuts, custom = _decode(bag)
        assert custom["catcher"] == cb and len(cuts) == 1, (custom, cuts)
        t_cut, t = cuts[0], col["t"]
        pre = float(custom["pre_trigger_s"])
        assert pre == PRE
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


def test_the_default_sdcb_domain_is_the_next_one():
    """Without --sdcb-domain the SDCB bench takes ROS_DOMAIN_ID + 1 (the one below at the top of
    the range, 0 and 1 when ROS_DOMAIN_ID is unset): the end-to-end run above names its domain."""
    from sim_node.bringup import MAX_DOMAIN_ID, demo_domains
    assert demo_domains(None, env={"ROS_DOMAIN_ID": "7"}) == {"ddcb": 7, "sdcb": 8}
    assert demo_domains(None, env={}) == {"ddcb": 0, "sdcb": 1}
    assert demo_domains(None, env={"ROS_DOMAIN_ID": str(MAX_DOMAIN_ID)}) == {"ddcb": MAX_DOMAIN_ID,
                                                                           "sdcb": MAX_DOMAIN_ID - 1}
    assert demo_domains("9", env={"ROS_DOMAIN_ID": "7"}) == {"ddcb": 7, "sdcb": 9}


@pytest.mark.parametrize("args, env_id, expect", [
    (["--sdcb-domain", "233"], "0", "--sdcb-domain = '233' is refused: an integer 0-232"),
    (["--sdcb-domain", "5"], "5", "--sdcb-domain = 5 is refused: it must differ from ROS_DOMAIN_ID = 5 (the DDCB bench's)"),
    ([], "x", "ROS_DOMAIN_ID = 'x' is refused: an integer 0-232"),
])
def test_bad_demo_domain_is_refused_before_any_work(tmp_path, args, env_id, expect):
    bags = tmp_path / "bags"
    run = subprocess.run(BRINGUP + ["demo", "--bags", str(bags), *args], capture_output=True, text=True, timeout=300,
                         env={**os.environ, "ROS_DOMAIN_ID": env_id})
    assert run.returncode == 2 and run.stderr.strip().splitlines() == [f"amb-bench demo: {expect}"], run.stderr
    assert not bags.exists(), "nothing written"
