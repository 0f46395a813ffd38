"""amb-calibrate refuses bad input with one line and exit 2 before any drop runs (issue 20, item 4).

Over the real command: a refused call must leave no output directory behind (nothing
half-written) and print exactly one line naming the entry. "Before any drop runs" is checked by
the absence of the engine's start-up line ("dask scheduler ...") and of the output directory.
"""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

BIN = Path(sys.executable).parent


def run(args, tmp_path):
    return subprocess.run([str(BIN / "amb-calibrate"), *map(str, args), "--out", str(tmp_path / "out")],
                          capture_output=True, text=True, timeout=300)


@pytest.fixture()
def targets(tmp_path):
    p = tmp_path / "targets.yaml"
    p.write_text(yaml.safe_dump({"figures": {"t_bi_s": {"value": 0.04, "sigma": 0.005}}}))
    return p


def _refused(r, tmp_path, *words):
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [line for line in r.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("amb-calibrate: "), lines[0]
    for w in words:
        assert w in lines[0], (w, lines[0])
    assert "dask scheduler" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_unknown_key(tmp_path, targets):
    r = run([targets, "--fit", "contact.mu_dynamc=0.05:0.3"], tmp_path)
    _refused(r, tmp_path, "contact.mu_dynamc")


def test_low_not_below_high(tmp_path, targets):
    r = run([targets, "--fit", "contact.mu_dynamic=0.3:0.05"], tmp_path)
    _refused(r, tmp_path, "contact.mu_dynamic", "0.3:0.05", "LO must be below HI")
    r = run([targets, "--fit", "contact.mu_dynamic=0.1:0.1"], tmp_path)
    _refused(r, tmp_path, "LO must be below HI")


def test_range_outside_the_loaders_range(tmp_path, targets):
    # mu_dynamic above mu_static (0.2) is refused by the parameter loader: a box corner the model cannot run
    r = run([targets, "--fit", "contact.mu_dynamic=0.05:0.5"], tmp_path)
    _refused(r, tmp_path, "contact.mu_dynamic")


def test_target_without_uncertainty(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump({"figures": {"t_bi_s": {"value": 0.04}}}))
    _refused(run([p, "--fit", "contact.mu_dynamic=0.05:0.2"], tmp_path), tmp_path, "figures.t_bi_s", "uncertainty")
    p.write_text(yaml.safe_dump({"figures": {"t_bi_s": {"value": 0.04, "sigma": 0}}}))
    _refused(run([p, "--fit", "contact.mu_dynamic=0.05:0.2"], tmp_path), tmp_path, "figures.t_bi_s.sigma", "> 0")


def test_unknown_figure(tmp_path):
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump({"figures": {"t_bx_s": {"value": 0.04, "sigma": 0.01}}}))
    _refused(run([p, "--fit", "contact.mu_dynamic=0.05:0.2"], tmp_path), tmp_path, "figures.t_bx_s", "t_bi_s")


def test_bag_without_daq_channels(tmp_path):
    """A bag with the truth topics only (what a recorder without the DAQ's channels holds)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / "truth_only"
    S = ts.types["std_msgs/msg/String"]
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/amb/events", "std_msgs/msg/String", typestore=ts)
        w.write(c, 1000, ts.serialize_cdr(S(data='{"t": 1e-6, "kind": "power_cut", "cb": -1}'), "std_msgs/msg/String"))
    _refused(run([bag, "--fit", "contact.mu_dynamic=0.05:0.2"], tmp_path), tmp_path, str(bag), "no DAQ channels")


def test_missing_source(tmp_path):
    _refused(run([tmp_path / "nowhere", "--fit", "contact.mu_dynamic=0.05:0.2"], tmp_path), tmp_path, "nowhere")


def test_non_numeric_key(tmp_path, targets):
    r = run([targets, "--fit", "catcher_bearing.palmgren_load=0:1"], tmp_path)
    _refused(r, tmp_path, "catcher_bearing.palmgren_load", "not a number")


def test_the_examples_of_the_help_are_accepted_with_the_default_parameters(tmp_path, targets):
    """Every --fit of amb-calibrate's own --help examples passes the input checks with paper.yaml's
    defaults (a box corner with mu_dynamic above mu_static = 0.2, or a key paper.yaml does not
    have, was refused): pointed at an unreachable scheduler, the call gets past the checks to the
    engine (exit 3, the documented code of an engine that cannot be reached), not exit 2."""
    helptext = subprocess.run([str(BIN / "amb-calibrate"), "--help"], capture_output=True, text=True,
                              timeout=300).stdout
    fits = sorted({word for word in helptext.replace("\\", " ").split() if "=" in word and ":" in word
                   and not word.startswith("-") and "KEY" not in word})
    assert fits, helptext
    args = [targets]
    for fit in fits:
        args += ["--fit", fit]
    r = run([*args, "--scheduler", "tcp://127.0.0.1:1", "--connect-timeout", "1"], tmp_path)
    assert r.returncode == 3, (fits, r.returncode, r.stderr)


def test_bad_input_is_refused_before_the_work_is_even_imported(tmp_path):
    """"Before any work" includes loading it: a refusal must not import the plant library (numba),
    dask, scipy or matplotlib (they took 5-20 s of each refusal on a loaded CI machine). Checked
    on the modules the process holds, not on a time."""
    p = tmp_path / "t.yaml"
    p.write_text(yaml.safe_dump({"figures": {"t_bi_s": {"value": 0.04}}}))
    code = ("import sys; from amb_daq.calibrate.cli import main\n"
            f"rc = main([{str(p)!r}, '--fit', 'contact.mu_dynamic=0.05:0.2', '--out', {str(tmp_path / 'out')!r}])\n"
            "heavy = sorted(m for m in ('numba', 'distributed', 'scipy', 'matplotlib', 'rosbags', 'amb_plant')"
            " if m in sys.modules)\n"
            "print(rc, heavy)")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.stdout.split("\n")[0] == "2 []", (r.stdout, r.stderr)
    assert not (tmp_path / "out").exists()
