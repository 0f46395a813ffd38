"""Sobol sampling in campaign specs and the Sobol indices of `amb-campaign report` (issue 20, item 3).

- The indices against closed forms: the Ishigami function (Sobol's test function, known S1 and
  ST) and an additive function with one key that does nothing, fed through the same analysis the
  report runs (:func:`amb_plant.campaign.sobol.sobol_indices`) as the "model" of the points of
  the spec's design, with a scatter over seeds that the median takes out.
- The spec: a sobol sample gives N (d + 2) points; n not a power of two, a grid beside it or an
  integer key are refused (exit 2, one line) by the real command.
- Over the real commands: a tiny Sobol campaign (N = 2 over two keys, 0.02 s drops) runs and its
  report has the section with one row per metric and catcher.
"""
import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from amb_plant.campaign.sampling import sobol_design
from amb_plant.campaign.sobol import sobol_indices
from amb_plant.campaign.spec import check_spec

BIN = Path(sys.executable).parent
PI = math.pi
ISHIGAMI = {"x1": (-PI, PI), "x2": (-PI, PI), "x3": (-PI, PI)}


def ishigami_exact(a=7.0, b=0.1):
    """S1 and ST of f = sin x1 + a sin^2 x2 + b x3^4 sin x1 on [-pi, pi]^3 (Sobol & Levitan 1999)."""
    v1 = 0.5 * (1 + b * PI ** 4 / 5) ** 2
    v2 = a ** 2 / 8
    v13 = b ** 2 * PI ** 8 * (1 / 18 - 1 / 50)
    v = v1 + v2 + v13
    return {"x1": (v1 / v, (v1 + v13) / v), "x2": (v2 / v, v2 / v), "x3": (0.0, v13 / v)}


def _by_point(ranges, n, seed, f, scatter=0.0):
    """Three 'seeds' per design point: f and f +- scatter (their median is f)."""
    table = {}
    for row in sobol_design(ranges, n, seed):
        y = f(*row)
        table[tuple(float(x) for x in row)] = [y - scatter, y + scatter, y]
    return lambda p: table.get(p, [])


def test_ishigami_indices_match_the_closed_form():
    n = 2048
    f = lambda x1, x2, x3: math.sin(x1) + 7 * math.sin(x2) ** 2 + 0.1 * x3 ** 4 * math.sin(x1)  # noqa: E731
    idx, why = sobol_indices(_by_point(ISHIGAMI, n, 3, f, scatter=5.0), ISHIGAMI, n, 3, "y", n_boot=200)
    assert why is None
    for k, (s1, st) in ishigami_exact().items():
        # the estimator's error at N = 2048 is ~0.02 (Saltelli 2010); 0.05 leaves room, far below the indices' spread
        assert idx[k]["S1"] == pytest.approx(s1, abs=0.05), (k, idx[k])
        assert idx[k]["ST"] == pytest.approx(st, abs=0.05), (k, idx[k])


def test_a_key_that_does_nothing_has_zero_total_index():
    ranges = {"a": (0.0, 1.0), "b": (0.0, 2.0), "idle": (5.0, 6.0)}
    n = 1024
    idx, _ = sobol_indices(_by_point(ranges, n, 0, lambda a, b, idle: 3 * a + b), ranges, n, 0, "y", n_boot=100)
    # additive: S1 = ST = a_i^2 var_i / sum; var(3a) = 9/12, var(b) = 4/12
    assert idx["a"]["S1"] == pytest.approx(9 / 13, abs=0.03) and idx["a"]["ST"] == pytest.approx(9 / 13, abs=0.03)
    assert idx["b"]["ST"] == pytest.approx(4 / 13, abs=0.03)
    assert abs(idx["idle"]["ST"]) < 1e-9 and abs(idx["idle"]["S1"]) < 1e-9


def test_a_point_without_value_is_reported_not_guessed():
    ranges = {"a": (0.0, 1.0), "b": (0.0, 1.0)}
    idx, why = sobol_indices(lambda p: [], ranges, 4, 0, "y")
    assert idx is None and "no value at design point 0" in why


SOBOL = {"catcher": "ddcb", "seeds": [1], "after_drop_s": 0.02,
         "sample": {"method": "sobol", "n": 2, "seed": 4,
                    "ranges": {"contact.mu_dynamic": [0.05, 0.15], "contact.damping_factor_s_per_m": [0.05, 0.5]}}}


def test_the_spec_gives_the_saltelli_design():
    c = check_spec(SOBOL)
    assert len(c.points) == 2 * (2 + 2)
    design = sobol_design({k: tuple(v) for k, v in SOBOL["sample"]["ranges"].items()}, 2, 4)
    assert [tuple(p.values()) for p in c.points] == [tuple(map(float, r)) for r in design]


@pytest.mark.parametrize("change, words", [
    ({"n": 3}, "sample.n = 3 is not accepted for sample.method sobol: a power of two"),
    ({"ranges": {"amb.turns": [100, 140]}}, "amb.turns is a whole number"),
])
def test_bad_sobol_spec_refused(tmp_path, change, words):
    spec = {**SOBOL, "sample": {**SOBOL["sample"], **change}}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    r = subprocess.run([str(BIN / "amb-campaign"), "run", str(p), "--out", str(tmp_path / "o")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and words in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_sobol_with_a_grid_refused(tmp_path):
    spec = {**SOBOL, "grid": {"contact.mu_static": [0.2, 0.3]}}
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(spec))
    r = subprocess.run([str(BIN / "amb-campaign"), "run", str(p), "--out", str(tmp_path / "o")], capture_output=True,
                       text=True, timeout=300)
    assert r.returncode == 2 and "cannot be combined with a grid" in r.stderr, r.stderr


def test_report_gives_the_indices_of_a_sobol_campaign(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(yaml.safe_dump(SOBOL))
    out = tmp_path / "o"
    r = subprocess.run([str(BIN / "amb-campaign"), "run", str(p), "--out", str(out), "--workers", "1", "--quiet"],
                       capture_output=True, text=True, timeout=1800)
    assert r.returncode == 0, r.stderr
    r = subprocess.run([str(BIN / "amb-campaign"), "report", str(out), "--bootstrap", "50"], capture_output=True,
                       text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    md = (out / "report" / "REPORT.md").read_text()
    section = md.split("## Sobol indices", 1)[1]
    rows = [line for line in section.splitlines() if line.startswith("| ") and "DDCB" in line]
    assert any(line.startswith("| peak contact force") for line in rows), section[:2000]
    cells = rows[0].split("|")[3:-1]
    assert len(cells) == 4 and all("+-" in c for c in cells), rows[0]
