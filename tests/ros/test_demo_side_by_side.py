"""`amb-bench demo` as the user runs it (short windows): the DDCB and SDCB benches side by side,
each on its own ROS domain, two complete bags (read back with rosbags, not the DAQ's reader), one
per catcher, then amb-analyze. Bad domain values are refused before any work."""
from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from _graph import Domain

sys.path.insert(0, str(Path(__file__).parents[1] / "faults"))     # the bag readers of the fault tests
from _faults import metadata_counts, read_bag_raw, window_coverage  # noqa: E402

BRINGUP = [sys.executable, "-m", "sim_node.bringup"]
PRE, POST, SLACK = 0.005, 0.01, 0.02        # s of sim time: a short drop record, the demo's own flow
RATE = 1e5                                  # Hz, the bench's control sample rate (config/bench.yaml)


@pytest.fixture()
def second_domain():
    d = Domain()
    yield d
    d.release()


def test_demo_records_both_drops_side_by_side_on_two_domains(tmp_path, domain, second_domain):
    bags = tmp_path / "bags"
    cmd = BRINGUP + ["demo", "--bags", str(bags), "--after-drop", str(POST), "--sdcb-domain", str(second_domain.id),
                     "--set", f"daq_node.pre_trigger_s={PRE}", "--set", f"daq_node.arrival_slack_s={SLACK}"]
    run = subprocess.run(cmd, env={**os.environ, **domain.env()}, capture_output=True, text=True,
                         timeout=1800)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-4000:]
    assert (f"side by side on ROS_DOMAIN_ID {domain.id} (DDCB) and {second_domain.id} (SDCB)") in run.stdout
    done = re.search(r"amb-bench demo: done: bags (\S+) and (\S+)", run.stdout)
    assert done, out[-3000:]
    for catcher, bag in zip(("ddcb", "sdcb"), done.groups()):
        assert Path(bag).parent == bags.resolve() and catcher in Path(bag).name, bag
        msgs, meta = read_bag_raw(bag)
        assert {t: len(v) for t, v in msgs.items()} == {t: n for t, n in metadata_counts(meta).items() if n}
        assert meta["custom_data"]["trigger"] == "power_cut"
        t_cut = float(meta["custom_data"]["trigger_time"])
        problems = window_coverage(msgs, t_cut, PRE, POST, RATE)
        assert not problems, f"{catcher}: " + "\n".join(problems)
    # amb-analyze ran on the pair (its comparison names both runs)
    assert run.stdout.count("amb_daq.report") == 1 and "--compare" in run.stdout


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
