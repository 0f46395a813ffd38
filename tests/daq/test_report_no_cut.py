"""amb-analyze of a recording that holds no power cut (a manual recording of the levitated rotor):
the report says so, draws the levitated figures and gives no drop metrics (issue: it used to fall
back to the trigger time and report a "power cut" and drop metrics there)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np

from amb_daq.params import load_instruments
from amb_daq.session import DaqSession, RosbagsCodec, SessionOptions
from amb_plant.truth import COLUMN, TRUTH_COLUMNS

TS = 1e-5                                                  # s, the control sample period
LOOP_COLUMNS = ("t", "k", "v_x1", "v_y1", "v_x2", "v_y2", "i_x1", "i_y1", "i_x2", "i_y2",
                "zeta_x1", "zeta_y1", "zeta_x2", "zeta_y2")


def _manual_bag_of_the_levitated_rotor(tmp_path, params, drop, k0, k1):
    """A DaqSession fed as daq_node is (truth and loop batches of 100 samples) with the drop's rows
    before its cut, recorded by start_recording/stop_recording (the /daq services' calls)."""
    codec = RosbagsCodec()
    s = DaqSession(params, load_instruments(), codec,
                   SessionOptions(bag_root=str(tmp_path), pre_trigger=0.0, auto_trigger=False))

    def feed(ka, kb):
        for kk in range(ka, kb, 100):
            k = np.arange(kk, min(kk + 100, kb))
            rows = drop.truth[np.clip(np.searchsorted(drop.t, k * TS - 1e-12), 0, len(drop.t) - 1)].copy()
            rows[:, 0] = k * TS
            s.on_input("/amb/truth/signals", codec.multiarray(list(TRUTH_COLUMNS), rows))
            loop = np.zeros((k.size, len(LOOP_COLUMNS)))
            loop[:, 0], loop[:, 1], loop[:, 2:6], loop[:, 10:14] = k * TS, k, 2.5, 1.0
            s.on_input("/amb/truth/loop", codec.multiarray(LOOP_COLUMNS, loop))
    feed(0, k0)
    assert s.start_recording()[0]
    feed(k0, k1)
    ok, message = s.stop_recording()
    assert ok, message
    bag = s.last_bag
    s.close()
    return Path(bag)


def test_a_recording_without_a_cut_is_reported_as_levitated(tmp_path, params, ddcb_drop):
    k_cut = int(ddcb_drop.t_cut / TS)
    k0, k1 = 200, min(k_cut - 100, 2200)                   # levitated samples, well before the cut
    assert k1 - k0 >= 1000, f"the drop's cut at {ddcb_drop.t_cut} s leaves too little levitated record"
    bag = _manual_bag_of_the_levitated_rotor(tmp_path, params, ddcb_drop, k0, k1)
    out = tmp_path / "report"
    run = subprocess.run([sys.executable, "-m", "amb_daq.report", str(bag), "--out", str(out)],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    assert "no power cut in this recording" in run.stdout, run.stdout
    summary = json.loads((out / "summary.json").read_text())
    (r,) = summary["runs"]
    assert r["t_cut_s"] is None and r["sim"] == {} and r["daq"] == {}
    lev = r["levitated"]
    assert lev["trigger"] == "service"
    # the expected orbit from the drop's own arrays at the recorded samples (not from the bag)
    times = np.arange(k0, k1) * TS
    idx = np.clip(np.searchsorted(ddcb_drop.t, times - 1e-12), 0, len(ddcb_drop.t) - 1)
    radius = np.hypot(ddcb_drop.truth[idx, COLUMN["left_journal_x"]], ddcb_drop.truth[idx, COLUMN["left_journal_y"]])
    assert math.isclose(lev["max_journal_radius_m"], float(np.max(radius)), rel_tol=1e-12)
    clearance = params.contact.bore_radius - params.rotor.journal_radius
    assert lev["max_journal_radius_fraction_of_clearance"] < 0.3          # levitated: ISO 14839-2 zone A
    assert lev["touched_catcher_bearing"] == {"left": False, "right": False}
    assert math.isclose(lev["rotor_speed_hz"], params.rotor.spin_speed / (2 * math.pi), rel_tol=1e-6)
    assert lev["record_s"][0] <= k0 * TS + 1e-9 and lev["record_s"][1] >= (k1 - 1) * TS - 1e-9
    text = (out / "summary.md").read_text()
    assert "NO POWER CUT" in text and "power cut at t =" not in text, text
    assert f"{np.max(radius) * 1e6:.1f} um ({np.max(radius) / clearance:.3f} x clearance)" in text
    assert "n/a (no power cut)" in text
    for name in summary["figures"]:
        assert Path(name).stat().st_size > 10_000, name      # drawn, not an empty canvas
