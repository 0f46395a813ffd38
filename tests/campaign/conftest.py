"""Shared pieces of the campaign tests: the small campaign of the issue and its reference, the
sequential `amb-drop --json` summaries (the user's command, one process per drop)."""
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml

from _run_once import shared_dir

BIN = Path(sys.executable).parent

#: 2 grid values x 2 seeds x 2 catchers, 0.05 s after the drop (issue 10, "How it is checked")
SMALL = {"catcher": ["ddcb", "sdcb"], "seeds": [1, 2], "after_drop_s": 0.05,
         "grid": {"contact.mu_dynamic": [0.05, 0.1]}}
#: amb-drop's JSON keys that measure the computer, not the drop
TIMING_KEYS = ("wall_s",)


def write_spec(path: Path, spec: dict) -> Path:
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


def run_cmd(args, timeout=600, **kw):
    return subprocess.run([str(BIN / args[0]), *map(str, args[1:])], capture_output=True, text=True,
                          timeout=timeout, **kw)


def read_rows(out_dir: Path) -> list[dict]:
    return pq.read_table(out_dir / "results.parquet").to_pylist()


#: the drop of SMALL whose full record the reference run also writes (`amb-drop --save`)
HISTORY_DROP = (0.05, "ddcb", 2)


def _reference_file(key) -> str:
    mu, cb, seed = key
    return f"{mu}_{cb}_{seed}.json"


#: the drops of SMALL, (mu_dynamic, cb, seed)
REFERENCE_DROPS = [(mu, cb, seed) for mu in SMALL["grid"]["contact.mu_dynamic"] for cb in SMALL["catcher"]
                   for seed in SMALL["seeds"]]


def _run_reference_drops(d: Path) -> None:
    """`amb-drop --json` for each drop of SMALL into ``d``, two processes at a time (the machine
    has two cores). The run of HISTORY_DROP also writes its full record with --save (which leaves
    the JSON as it is, wall_s apart: checked when this was introduced), so the history test
    compares with it instead of running the same drop once more."""
    jobs = REFERENCE_DROPS
    for i in range(0, len(jobs), 2):
        procs = []
        for key in jobs[i:i + 2]:
            mu, cb, seed = key
            cmd = [str(BIN / "amb-drop"), "--cb", cb, "--seed", str(seed), "--after-drop", "0.05",
                   "--set", f"contact.mu_dynamic={mu}", "--json", str(d / _reference_file(key)), "--quiet"]
            if key == HISTORY_DROP:
                cmd += ["--save", str(d / "history.npz")]
            procs.append(subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))
        for p in procs:
            _, err = p.communicate(timeout=600)
            assert p.returncode == 0, err


@pytest.fixture(scope="session")
def reference_dir(tmp_path_factory):
    """The reference drops' files, made once per run (tests/_run_once.py: the workers share them)."""
    return shared_dir(tmp_path_factory, "amb_drop_reference", _run_reference_drops)


@pytest.fixture(scope="session")
def reference(reference_dir):
    """{(mu_dynamic, cb, seed): amb-drop --json summary} for the drops of SMALL."""
    return {key: json.loads((reference_dir / _reference_file(key)).read_text()) for key in REFERENCE_DROPS}


@pytest.fixture(scope="session")
def reference_history(reference, reference_dir):
    """The full record `amb-drop --save` wrote for HISTORY_DROP (npz, as amb-drop writes it)."""
    return np.load(reference_dir / "history.npz", allow_pickle=False)


def assert_rows_match_reference(rows, reference):
    """One row per reference drop, and each row carries every key of amb-drop's JSON with the
    same value (bit for bit: same code, same inputs, same steps), timing keys apart."""
    by_drop = {(r["contact.mu_dynamic"], r["cb"], r["seed"]): r for r in rows}
    assert len(rows) == len(by_drop) == len(reference)
    assert set(by_drop) == set(reference)
    for key, ref in reference.items():
        row = by_drop[key]
        for k, v in ref.items():
            if k in TIMING_KEYS:
                continue
            assert row[k] == v, (key, k, row[k], v)
