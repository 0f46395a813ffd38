"""An axis whose lines do not settle is marked, not silently graded (outside tester: a controller
with a 0.5 %-damped mode at 300 Hz read 3.08, zone B, where its loop's continuous peak is 4.70,
zone C, with the warning only in a note)."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import yaml

import _analytic as A
from amb_plant import load_parameters


def _lightly_damped_law(params, f_hz=300.0, zeta_num=0.02, zeta_den=0.005):
    """The paper's PID times (s^2 + 2 zn w s + w^2) / (s^2 + 2 zd w s + w^2): a resonant mode of the law."""
    num, den = A.pid_tf(params.controller)
    w = 2 * math.pi * f_hz
    return (np.polymul(num, [1.0, 2 * zeta_num * w, w * w]).tolist(),
            np.polymul(den, [1.0, 2 * zeta_den * w, w * w]).tolist())


def test_a_lightly_damped_loop_is_marked_unsettled_and_its_peak_under_the_continuous_one(tmp_path):
    params = load_parameters()
    num, den = _lightly_damped_law(params)
    law = tmp_path / "resonant.yaml"
    law.write_text(yaml.safe_dump({"type": "transfer_function", "domain": "s", "discretisation": "tustin",
                                   "num": num, "den": den}))
    peak, f_peak = A.peak(params, 200.0, 400.0, 4000, num=num, den=den)
    assert 4.0 < peak < 5.0 and abs(f_peak - 303) < 3          # the loop itself: zone C at ~303 Hz
    out = tmp_path / "q.json"
    run = subprocess.run([sys.executable, "-m", "amb_plant.qualify_cli", "--controller", str(law), "--channels", "x1",
                          "--f-min-hz", "250", "--f-max-hz", "350", "--no-liftoff", "--no-restore", "--quiet",
                          "--json", str(out)], capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr
    x1 = json.loads(out.read_text())["sensitivity"]["x1"]
    assert x1["settled"] is False and x1["repeatability"] > 0.007, x1
    assert "settle periods added" in x1["note"], x1["note"]
    assert x1["peak"] < peak                                    # what the flag warns of: under-read
    assert "x1 " in run.stdout and "UNSETTLED" in run.stdout, run.stdout
