"""amb-campaign report on a results directory whose answers are known by construction (no drops
run): whirl map counts, medians and their intervals, ratio of medians, sensitivities."""
import re

import numpy as np
import pytest

from amb_plant.campaign.report import median_ci, ratio_ci
from amb_plant.campaign.store import ResultStore
from conftest import run_cmd

MU = (0.05, 0.1, 0.2)
SPEED = (100.0, 200.0)


def _rows():
    """Peak force = 1000 mu (DDCB) and 2000 mu (SDCB) times a seed factor; backward whirl where
    mu = 0.2 and speed = 200 Hz (both catchers), bouncing elsewhere."""
    rows = []
    for mu in MU:
        for speed in SPEED:
            for cb, scale in (("ddcb", 1000.0), ("sdcb", 2000.0)):
                for seed, factor in enumerate((0.9, 1.0, 1.1, 1.05, 0.95)):
                    bw = mu == 0.2 and speed == 200.0
                    rows.append({"contact.mu_dynamic": mu, "rotor.spin_speed_hz": speed, "cb": cb, "seed": seed,
                                 "peak_contact_force_left_N": scale * mu * factor,
                                 "whirl_class_left": "backward whirl" if bw else "bouncing",
                                 "backward_whirl_s_left": 0.2 if bw else 0.0,
                                 "code_version": "test", "task_key": f"drop-{mu}-{speed}-{cb}-{seed}"})
    return rows


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    d = tmp_path_factory.mktemp("report")
    store = ResultStore(d)
    store.lock()
    for r in _rows():
        store.write_row(r)
    store.compact()
    store.write_json(store.campaign, {"coordinates": ["contact.mu_dynamic", "rotor.spin_speed_hz"]})
    store.unlock()
    run = run_cmd(["amb-campaign", "report", d, "--bootstrap", 500])
    assert run.returncode == 0, run.stderr
    return d / "report", (d / "report" / "REPORT.md").read_text()


def test_whirl_map_counts_and_figure(report):
    out, text = report
    assert (out / "whirl_map.png").stat().st_size > 5000
    table = text.split("## Whirl map")[1].split("## Sensitivities")[0]
    for cb in ("DDCB", "SDCB"):
        line = next(l for l in table.splitlines() if l.startswith(f"| 0.2 | 200 | {cb} |"))
        assert line.endswith("| 0 | 0 | 0 | 0 | 5 |")          # free, bouncing, rolling, fw, bw
        line = next(l for l in table.splitlines() if l.startswith(f"| 0.05 | 100 | {cb} |"))
        assert line.endswith("| 0 | 5 | 0 | 0 | 0 |")


def test_medians_and_the_ratio_of_medians(report):
    """Each cell's median is 1000 mu (DDCB) and 2000 mu (SDCB), so the ratio of the medians is
    0.5; the seeds differ within a cell, so its bootstrap interval is no point and brackets 0.5."""
    _, text = report
    section = text.split("### peak contact force, left (0-0.2 s) (N)")[1].split("###")[0]
    line = next(l for l in section.splitlines() if l.startswith("| mu_dynamic=0.1, spin_speed_hz=200 |"))
    assert "| 100 [" in line and "| 200 [" in line
    ratio, lo, hi = map(float, re.search(r"\| ([\d.]+) \[([\d.]+), ([\d.]+)\] \|$", line).groups())
    assert ratio == 0.5 and lo < 0.5 < hi


def test_sensitivity_of_a_proportional_metric(report):
    """Peak force proportional to mu: the medians per mu level are 1000 mu, a line through the
    origin, so the elasticity d ln F / d ln mu at the means is exactly 1; the levels' ranges do not
    overlap, so rho is large (below 1 only through the ties of mu). The force does not depend on
    the speed: the same values at both speeds give rho = 0 and a flat line, S = 0."""
    _, text = report
    section = text.split("## Sensitivities")[1]
    line = next(l for l in section.splitlines() if l.startswith("| peak contact force, left (0-0.2 s) | DDCB |"))
    mu_cell, speed_cell = line.split("|")[3:5]
    rho, s = re.search(r"([+-][\d.]+) \(p=.*\), S=([+-][\d.]+)", mu_cell).groups()
    assert float(rho) > 0.9 and s == "+1.00"
    rho_speed, s_speed = re.search(r"([+-][\d.]+) \(p=.*\), S=(\S+)", speed_cell).groups()
    assert float(rho_speed) == 0.0 and abs(float(s_speed)) == 0.0


def test_bootstrap_intervals_cover_the_true_median_at_their_level():
    """Coverage of the percentile bootstrap interval of a median, for samples of 15 from a
    normal law: over 200 repetitions it holds the true median in 95 % +- a few (binomial sd of
    200 trials at 0.95 is 1.5 %, and the percentile method runs a little low for small samples:
    accepted 88-99 %). The ratio of two independent samples' medians likewise."""
    rng = np.random.default_rng(5)
    hit = hit_ratio = 0
    for _ in range(200):
        a = rng.normal(10.0, 1.0, 15)
        b = rng.normal(20.0, 2.0, 15)
        _, (lo, hi) = median_ci(a, 400, rng)
        hit += lo <= 10.0 <= hi
        _, (lo, hi) = ratio_ci(a, b, 400, rng)
        hit_ratio += lo <= 0.5 <= hi
    assert 0.88 <= hit / 200 <= 0.99
    assert 0.88 <= hit_ratio / 200 <= 0.99
