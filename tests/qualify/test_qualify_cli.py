"""amb-qualify as the user runs it: JSON keys, the report's files, the lift-off, and exit code 2 with
one line for a bad controller file or an excitation that would reach the catcher bearings."""
from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest
import yaml

SHORT = ["--channels", "x1", "--resolution-hz", "100", "--f-min-hz", "100", "--f-max-hz", "2000", "--periods", "1",
         "--settle-periods", "1", "--no-restore", "--no-nonlinear", "--quiet"]


def _run(args, timeout=600):
    return subprocess.run([sys.executable, "-m", "amb_plant.qualify_cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def test_json_report_and_lift_off(tmp_path, params):
    """The rotor lifted from rest on the catcher bearings ends centred: at standstill there is no
    unbalance, and the PID's integrator removes the static offset (final radius < 1 um, against
    the 125 um it started from)."""
    out = tmp_path / "q.json"
    run = _run([*SHORT, "--json", str(out), "--report", str(tmp_path / "report")])
    assert run.returncode == 0, run.stderr[-2000:]
    d = json.loads(out.read_text())
    assert set(d["sensitivity"]) == {"x1"}
    x1 = d["sensitivity"]["x1"]
    assert {"peak", "peak_db", "peak_hz", "zone"} <= set(x1) and x1["zone"] == d["zone"] == "A"
    assert abs(x1["peak_db"] - 20 * math.log10(x1["peak"])) < 1e-9
    lift = d["liftoff"]["linear"]
    assert lift["lifted_off"] is True and 0.0 <= lift["t_liftoff_s"] < lift["t_settle_s"] < 0.05
    assert lift["final_radius_m"] < 1e-6
    assert d["orbit"]["zone"] == "A"
    for name in ("qualification.md", "bode_gs.png", "nyquist_go.png", "orbit.png", "transients.png"):
        assert (tmp_path / "report" / name).stat().st_size > 1000, name
    assert "| x1 |" in (tmp_path / "report" / "qualification.md").read_text()


def test_bad_controller_file_and_touching_amplitude_exit_2_with_one_line(tmp_path):
    path = tmp_path / "law.yaml"
    path.write_text(yaml.safe_dump({"type": "transfer_function", "domain": "s", "num": [1.0], "den": [1.0, 1.0]}))
    run = _run([*SHORT, "--controller", str(path)])
    assert run.returncode == 2
    assert run.stderr.strip() == (f"amb-qualify: controller file {path}: entry 'discretisation' = None is not "
                                  f"accepted: domain s needs tustin or zoh")
    run = _run([*SHORT, "--amplitude", "1.0"])
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1
    assert lines[0].startswith("amb-qualify: excitation: entry 'amplitude' = 1 V is not accepted") and \
        "onto the catcher bearings" in lines[0]


def _bad_law(tmp_path):
    path = tmp_path / "huge.yaml"
    path.write_text(yaml.safe_dump({"type": "transfer_function", "domain": "s", "discretisation": "tustin",
                                    "num": [1e300, 1e300], "den": [1.0, 1.0]}))
    return ["--controller", str(path)], "entry 'num' = [1e+300, 1e+300] is not accepted"


def _unwritable(tmp_path):
    """A report directory under a plain file: no user (root included) can create it."""
    blocker = tmp_path / "blocker"
    blocker.write_text("")
    return ["--report", str(blocker / "out")], f"option --report = '{blocker / 'out'}' is not accepted: cannot write"


def test_a_json_path_that_is_a_directory_is_refused_before_any_work(tmp_path):
    """Outside tester: `--json DIR` ran the whole qualification, then failed with a traceback. Now one
    line, exit 2, nothing created (the check no longer makes directories either)."""
    run = _run([*[a for a in SHORT if a != "--quiet"], "--json", str(tmp_path), "--report", str(tmp_path / "r")],
               timeout=600)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1, run.stderr[-2000:]
    assert lines[0] == f"amb-qualify: option --json = '{tmp_path}' is not accepted: cannot write: {tmp_path} is a directory, not a file"
    assert run.stdout == "" and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("case", [
    lambda tmp: (["--resolution-hz", "0"], "option resolution_hz = 0.0 is out of range: accepted (0, 50000) Hz (below Nyquist)"),
    lambda tmp: (["--resolution-hz", "-1"], "option resolution_hz = -1.0 is out of range: accepted (0, 50000) Hz (below Nyquist)"),
    # Nyquist itself: the message named (0, 50000] and refused 50000 (0.5 / Ts rounds below it)
    lambda tmp: (["--f-max-hz", "50000"], "option f_max_hz = 50000.0 is out of range: accepted (0, 50000) Hz (below Nyquist)"),
    lambda tmp: (["--channels", ""], "option channels = '' is not accepted: choose one or more of x1, y1, x2, y2"),
    lambda tmp: (["--seed", "-1"], "option seed = -1 is out of range: accepted 0..4294967295"),
    _bad_law,
    _unwritable,
], ids=["resolution-0", "resolution-negative", "f-max-nyquist", "channels-empty", "seed-negative", "coefficients-1e300",
        "report-unwritable"])
def test_bad_input_one_line_exit_2_before_any_work(tmp_path, case):
    """The user's command with one bad input: exit 2, one line on stderr naming the option and the
    accepted range, nothing on stdout (no zone printed: the run never started), no report written."""
    args, expected = case(tmp_path)
    run = _run([*[a for a in SHORT if a != "--quiet"], *args, "--json", str(tmp_path / "q.json")], timeout=600)
    lines = run.stderr.strip().splitlines()
    assert run.returncode == 2, run.stderr[-2000:]
    assert len(lines) == 1 and lines[0].startswith("amb-qualify: ") and expected in lines[0], lines
    assert run.stdout == "" and not (tmp_path / "q.json").exists()
