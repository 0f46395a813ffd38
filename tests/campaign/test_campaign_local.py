"""amb-campaign on a LocalCluster of two worker processes (loopback), as a user runs it: equal to
sequential amb-drop, re-run recomputes nothing, status and report, amb-drop --ensemble on the
same engine. (Ctrl-C and crashes: test_campaign_cluster.py, on the external cluster.)"""
import json
import os
import re
import numpy as np
import pytest

from amb_plant.campaign.store import ResultStore
from conftest import HISTORY_DROP, SMALL, assert_rows_match_reference, read_rows, run_cmd, write_spec


@pytest.fixture(scope="module")
def local_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("campaign_local")
    spec = write_spec(d / "small.yaml", SMALL)
    out = d / "out"
    run = run_cmd(["amb-campaign", "run", spec, "--out", out, "--workers", 2, "--save-histories"])
    return spec, out, run


def test_local_campaign_equals_sequential_amb_drop_row_for_row(local_run, reference):
    spec, out, run = local_run
    assert run.returncode == 0, run.stderr
    rows = read_rows(out)
    assert_rows_match_reference(rows, reference)
    # the drops ran on the two worker processes of the LocalCluster, not in the driver
    assert len({r["worker"] for r in rows}) == 2
    assert all(re.search(r"tcp://127\.0\.0\.1:\d+$", r["worker"]) for r in rows)
    assert len({r["task_key"] for r in rows}) == 8
    assert not list((out / "parts").glob("*.parquet"))          # compacted


def test_run_prints_counts_dashboard_and_progress(local_run):
    _, _, run = local_run
    err = run.stderr
    assert "8 drops (2 points x 2 catchers x 2 seeds): 0 done, 8 to run" in err
    assert re.search(r"dask scheduler tcp://127\.0\.0\.1:\d+, 2 workers; dashboard http://127\.0\.0\.1:\d+/status", err)
    assert "8/8" in err                                          # the progress bar's last state


def test_rerun_recomputes_nothing(local_run):
    """Same spec, same directory: every key is found done, no cluster is even started, and the
    rows (with their recorded task wall times) are the ones of the first run."""
    spec, out, _ = local_run
    before = read_rows(out)
    mtime = (out / "results.parquet").stat().st_mtime_ns
    run = run_cmd(["amb-campaign", "run", spec, "--out", out, "--workers", 2, "--save-histories"])
    assert run.returncode == 0, run.stderr
    assert "8 done, 0 to run" in run.stderr
    assert "dask scheduler" not in run.stderr
    assert read_rows(out) == before
    assert (out / "results.parquet").stat().st_mtime_ns == mtime


def test_histories_are_the_drops_full_records(local_run, reference_history):
    """--save-histories: one npz per drop, readable without pickle; for a fixed-length drop it
    holds every output row, the record `amb-drop --save` writes for the same drop (written by
    the reference run of that drop, conftest.HISTORY_DROP)."""
    _, out, _ = local_run
    rows = read_rows(out)
    mu, cb, seed = HISTORY_DROP
    row = next(r for r in rows if r["cb"] == cb and r["seed"] == seed and r["contact.mu_dynamic"] == mu)
    h = np.load(out / "histories" / f"{row['task_key']}.npz", allow_pickle=False)
    assert len(list((out / "histories").glob("*.npz"))) == 8
    assert h["truth"].shape == (row["history_rows"], len(h["columns"]))
    assert set(h["whirl_class"]) <= {"free", "bouncing", "rolling contact", "forward whirl", "backward whirl"}
    ref = reference_history
    assert list(h["columns"]) == list(ref["columns"])
    np.testing.assert_array_equal(h["truth"], ref["truth"])
    assert float(h["t_cut"]) == float(ref["t_cut"])
    contacts = int(np.count_nonzero((h["event_kind"] == list(h["event_kinds"]).index("contact")) & (h["event_cb"] == 0)))
    assert contacts == row["impacts_left"]
    ref_kind = ref["event_kinds"][ref["event_kind"]]
    ref_contacts = int(np.count_nonzero((ref_kind == "contact") & (ref["event_cb"] == 0)
                                        & (ref["event_t"] >= float(ref["t_cut"]))))
    assert contacts == ref_contacts


def test_status_counts_the_drops(local_run):
    _, out, _ = local_run
    run = run_cmd(["amb-campaign", "status", out])
    assert run.returncode == 0, run.stderr
    text = run.stdout
    assert re.search(r"drops in the spec: 8\b", text)
    assert re.search(r"done:\s+8\b", text)
    assert re.search(r"running:\s+0\b.*no driver running", text)
    assert re.search(r"failed:\s+0\b", text)
    assert re.search(r"pending:\s+0\b", text)


def test_report_medians_and_ratio_with_their_intervals(local_run):
    """The report's DDCB/SDCB ratio of the median peak force at each grid point equals the ratio
    computed here from results.parquet, and its bootstrap interval brackets it; figures exist."""
    _, out, _ = local_run
    run = run_cmd(["amb-campaign", "report", out])
    assert run.returncode == 0, run.stderr
    report = out / "report" / "REPORT.md"
    text = report.read_text()
    for fig in ("fig_peak_contact_force_left_N.png", "sensitivity.png"):
        assert (out / "report" / fig).stat().st_size > 5000
        assert f"({fig})" in text
    rows = read_rows(out)
    section = text.split("### peak contact force, left (0-0.2 s) (N)")[1].split("###")[0]
    for mu in SMALL["grid"]["contact.mu_dynamic"]:
        med = {cb: np.median([r["peak_contact_force_left_N"] for r in rows
                              if r["cb"] == cb and r["contact.mu_dynamic"] == mu]) for cb in ("ddcb", "sdcb")}
        line = next(l for l in section.splitlines() if l.startswith(f"| mu_dynamic={mu:g} |"))
        ratio, lo, hi = map(float, re.search(r"\| ([\d.]+) \[([\d.]+), ([\d.]+)\] \|$", line).groups())
        assert ratio == pytest.approx(med["ddcb"] / med["sdcb"], rel=2e-3)      # 3 significant digits
        assert lo <= ratio <= hi
    assert "## Whirl map" in text and "## Sensitivities" in text
    assert "ISO 76 static limit for ball bearings: 4.2 GPa" in text


def test_parts_left_by_a_crash_are_compacted_once(tmp_path):
    """A driver killed between writing a part and compacting (or during compaction) leaves parts
    that results.parquet may already hold, and temporary files: the next read counts each key
    once and ignores the half-written temporary."""
    store = ResultStore(tmp_path)
    store.lock()
    rows = [{"task_key": f"drop-{i}", "cb": "ddcb", "seed": i, "x": float(i)} for i in range(3)]
    for r in rows:
        store.write_row(r)
    store.compact()
    store.write_row({**rows[0], "x": 10.0})          # rewritten after compaction (newer wins)
    (store.parts / ".drop-9.parquet.tmp-1").write_bytes(b"PAR1 half")   # a write cut short
    table = store.read_table()
    assert table.num_rows == 3
    assert sorted(table.column("x").to_pylist()) == [1.0, 2.0, 10.0]
    assert store.compact() == 3
    assert store.finished_keys() == {"drop-0", "drop-1", "drop-2"}
    store.unlock()


def test_amb_drop_ensemble_runs_on_the_engine_and_keeps_its_output(reference, tmp_path):
    """`amb-drop --ensemble 2` (seeds 1, 2) prints the same JSON layout as before (cb, seeds,
    statistics, runs with amb-drop's keys) and its runs equal the single-drop summaries."""
    path = tmp_path / "e.json"
    run = run_cmd(["amb-drop", "--cb", "sdcb", "--seed", 1, "--ensemble", 2, "--after-drop", 0.05,
                   "--set", "contact.mu_dynamic=0.1", "--processes", 2, "--json", path, "--quiet"])
    assert run.returncode == 0, run.stderr
    out = json.loads(path.read_text())
    assert list(out) == ["cb", "seeds", "statistics", "runs"]
    assert out["seeds"] == [1, 2]
    for summary in out["runs"]:
        ref = reference[(0.1, "sdcb", summary["seed"])]
        assert list(summary) == list(ref)
        assert {k: v for k, v in summary.items() if k != "wall_s"} == {k: v for k, v in ref.items() if k != "wall_s"}
    peak = [r["peak_contact_force_left_N"] for r in out["runs"]]
    assert out["statistics"]["peak_contact_force_left_N"]["median"] == pytest.approx(float(np.median(peak)), rel=1e-12)
    assert os.path.getsize(path) > 0
