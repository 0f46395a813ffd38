"""A bad spec is refused before any work (exit 2, one line naming the entry); grids and samples."""
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from amb_plant.campaign.cli import main
from amb_plant.campaign.spec import SpecError, check_spec

BIN = Path(sys.executable).parent

GOOD = {"catcher": ["ddcb", "sdcb"], "seeds": [1, 2], "after_drop_s": 0.05,
        "grid": {"contact.mu_dynamic": [0.05, 0.1]}}


def _spec(tmp_path, spec, name="spec.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(spec) if not isinstance(spec, str) else spec)
    return path


BAD = [
    ({**GOOD, "grd": {}}, "unknown spec key 'grd'"),
    ({**GOOD, "grid": {"contact.mu_dynamik": [0.1]}}, "grid.contact.mu_dynamik[0]: unknown parameter 'contact.mu_dynamik'"),
    ({**GOOD, "grid": {"contact.mu_dynamic": [0.05, -0.1]}},
     "grid.contact.mu_dynamic[1]: contact.mu_dynamic = -0.1 is out of range: accepted [0, 10]"),
    ({**GOOD, "grid": {"rotor.spin_speed_hz": [200.0, 900.0]}}, "grid.rotor.spin_speed_hz[1]: rotor.spin_speed_hz = 900.0 is out of range"),
    ({**GOOD, "grid": {}}, "grid is empty"),
    ({**GOOD, "grid": {"contact.mu_dynamic": []}}, "grid.contact.mu_dynamic is empty"),
    ({**GOOD, "grid": {"contact.mu_dynamic": 0.1}}, "grid.contact.mu_dynamic = 0.1 has the wrong type: accepted a list"),
    ({**GOOD, "grid": {"amb.turns": [130, 130.5]}}, "grid.amb.turns[1]: amb.turns = 130.5 must be a whole number"),
    ({**GOOD, "grid": {"contact.mu_dynamic": ["abc"]}}, "grid.contact.mu_dynamic[0]: contact.mu_dynamic = 'abc' has the wrong type"),
    ({**GOOD, "seeds": "three"}, "seeds = 'three' has the wrong type"),
    ({**GOOD, "seeds": [1, 1]}, "seeds = [1, 1] repeats a seed"),
    ({**GOOD, "seeds": [1, -2]}, "seeds[1] = -2 is out of range"),
    ({**GOOD, "seeds": 0}, "seeds = 0 is out of range"),
    ({**GOOD, "catcher": "tdcb"}, "catcher[0] = 'tdcb' is not accepted"),
    ({**GOOD, "after_drop_s": -1}, "after_drop_s = -1 is out of range: accepted (0, 10] s"),
    ({**GOOD, "after_drop_s": "long"}, "after_drop_s = 'long' has the wrong type"),
    ({k: v for k, v in GOOD.items() if k != "after_drop_s"} | {"coast_down": {"until_hz": 250, "max_s": 60}},
     "coast_down.until_hz = 250 must lie below the spin speed rotor.spin_speed_hz = 200 Hz"),
    ({k: v for k, v in GOOD.items() if k != "after_drop_s"} | {"coast_down": {"until_hz": 10}}, "coast_down.max_s is missing"),
    ({**GOOD, "coast_down": {"until_hz": 10, "max_s": 60}}, "after_drop_s and coast_down are both given"),
    ({**GOOD, "set": {"contact.mu_static": 0.07}}, "set: contact.mu_static = 0.07 must be >= contact.mu_dynamic = 0.1"),
    ({**GOOD, "set": {"contact.mu_static": 0.12}, "grid": {"contact.mu_dynamic": [0.1, 0.2]}},
     "grid.contact.mu_dynamic[1]: contact.mu_static = 0.12 must be >= contact.mu_dynamic = 0.2"),
    ({**GOOD, "grid": {"contact.mu_dynamic": [0.05, 0.15], "contact.mu_static": [0.1, 0.3]}},
     "grid point {'contact.mu_dynamic': 0.15, 'contact.mu_static': 0.1}: contact.mu_static = 0.1 must be >= "),
    ({**GOOD, "set": {"contact.mu_dynamic": 0.1}}, "grid.contact.mu_dynamic is also in set"),
    ({**GOOD, "set": {"rotor.mass_kg": -2.0}}, "set: rotor.mass_kg = -2.0 is out of range: accepted (0, inf] kg"),
    ({**GOOD, "params_file": "missing.yaml"}, "params_file: cannot read parameter file"),
    ({**GOOD, "sample": {"n": 4, "ranges": {"rotor.unbalance_eccentricity_mm": [0.004, 2.0]}}},
     "sample.ranges.rotor.unbalance_eccentricity_mm[1]: rotor.unbalance_eccentricity_mm = 2.0 is out of range"),
    ({**GOOD, "sample": {"n": 4, "method": "halton", "ranges": {"rotor.unbalance_eccentricity_mm": [0.004, 0.01]}}},
     "sample.method = 'halton' is not accepted: choose random or lhs or sobol"),
    ({**GOOD, "sample": {"n": 4, "method": "sobol", "ranges": {"rotor.unbalance_eccentricity_mm": [0.004, 0.01]}}},
     "sample.method = 'sobol' cannot be combined with a grid"),
    ({**GOOD, "sample": {"n": 4, "ranges": {"rotor.unbalance_eccentricity_mm": [0.01, 0.004]}}},
     "low must be below high"),
    ({**GOOD, "sample": {"n": 4, "ranges": {"catcher_bearing.palmgren_load": [0, 1]}}}, "is not a number and cannot be sampled"),
]


@pytest.mark.parametrize("spec,message", BAD, ids=[m[:40] for _, m in BAD])
def test_bad_spec_is_refused_with_one_line_naming_the_entry_before_any_work(tmp_path, capsys, spec, message):
    """Exit 2, a single stderr line naming the entry, and the results directory never created
    (no cluster, no part file: nothing ran)."""
    path = _spec(tmp_path, spec)
    out = tmp_path / "out"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert message in err, err
    assert not out.exists()


def test_bad_spec_refused_by_the_command_quickly(tmp_path):
    """The user's command: exit 2 and the message, in the time of the imports (no cluster)."""
    path = _spec(tmp_path, {**GOOD, "grid": {"contact.mu_dynamic": [0.05, 11.0]}})
    run = subprocess.run([str(BIN / "amb-campaign"), "run", str(path), "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        f"amb-campaign: {path}: grid.contact.mu_dynamic[1]: contact.mu_dynamic = 11.0 is out of range: accepted [0, 10]"]
    assert not (tmp_path / "out").exists()
    assert "dask" not in run.stderr.lower() and "scheduler" not in run.stderr, run.stderr  # no cluster


def test_yaml_errors_and_non_mappings_are_refused(tmp_path, capsys):
    for text, message in (("grid: [", "is not valid YAML"), ("- 1\n- 2\n", "the spec must be a mapping")):
        path = _spec(tmp_path, text)
        assert main(["run", str(path), "--out", str(tmp_path / "o")]) == 2
        assert message in capsys.readouterr().err


def test_full_factorial_grid_times_catchers_times_seeds():
    c = check_spec({"catcher": ["ddcb", "sdcb"], "seeds": 3, "grid": {"contact.mu_dynamic": [0.05, 0.1, 0.2],
                                                                     "rotor.spin_speed_hz": [100, 200]},
                    "set": {"contact.mu_static": 0.3}})
    assert c.seeds == (0, 1, 2)
    assert [tuple(p.values()) for p in c.points] == [(m, s) for m in (0.05, 0.1, 0.2) for s in (100, 200)]
    tasks = c.tasks()
    assert len(tasks) == 6 * 2 * 3 and len({t.key for t in tasks}) == len(tasks)
    # the resolved tree carries the point and the fixed overrides, as amb-drop --set would
    t = tasks[-1]
    assert t.params_tree["contact"]["mu_dynamic"] == 0.2 and t.params_tree["rotor"]["spin_speed_hz"] == 200
    assert t.params_tree["contact"]["mu_static"] == 0.3


def test_latin_hypercube_puts_one_point_in_every_stratum_and_is_reproducible():
    """n points, each of the n equal strata of every range holds exactly one (LHS); the same
    seed gives the same points, another seed others; integer parameters come out whole."""
    ranges = {"rotor.unbalance_eccentricity_mm": [0.002, 0.012], "contact.mu_dynamic": [0.05, 0.15],
              "catcher_bearing.inner_bearing.balls": [8, 16]}
    spec = {"seeds": [1], "sample": {"method": "lhs", "n": 8, "seed": 4, "ranges": ranges},
            "set": {"contact.mu_static": 0.3}}
    pts = check_spec(spec).points
    assert len(pts) == 8
    for key in ("rotor.unbalance_eccentricity_mm", "contact.mu_dynamic"):
        lo, hi = ranges[key]
        strata = np.floor((np.array([p[key] for p in pts]) - lo) / (hi - lo) * 8).astype(int)
        assert sorted(strata) == list(range(8)), key
    assert all(isinstance(p["catcher_bearing.inner_bearing.balls"], int) and 8 <= p["catcher_bearing.inner_bearing.balls"] <= 16
               for p in pts)
    assert check_spec(spec).points == pts
    other = check_spec({**spec, "sample": {**spec["sample"], "seed": 5}}).points
    assert other != pts


def test_random_sampling_stays_in_its_ranges_and_multiplies_the_grid():
    spec = {"seeds": [1], "grid": {"contact.mu_dynamic": [0.05, 0.1]},
            "sample": {"method": "random", "n": 5, "seed": 1, "ranges": {"rotor.spin_speed_hz": [100.0, 300.0]}}}
    c = check_spec(spec)
    assert len(c.points) == 2 * 5
    assert c.coordinates == ("contact.mu_dynamic", "rotor.spin_speed_hz")
    speeds = [p["rotor.spin_speed_hz"] for p in c.points]
    assert all(100.0 <= s <= 300.0 for s in speeds)
    assert speeds[:5] == speeds[5:]        # the same sample at each grid value


def test_spec_error_type():
    with pytest.raises(SpecError, match="unknown spec key 'x'"):
        check_spec({"x": 1})
