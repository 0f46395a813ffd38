"""Coast-downs with reduced histories (amb_plant/streamed_drop.py) against the full-rate record of
the same drop written by the user's command, `amb-drop --json --save`."""
import json
import math

import numpy as np
import pytest

from amb_plant import load_parameters
from amb_plant.streamed_drop import CHUNK_S, HEAD_S, TAIL_S, Duration, run_streamed_drop
from conftest import run_cmd

T = 0.6           # long enough for a decimated stretch between the full-rate head and tail


@pytest.fixture(scope="module")
def full_record(tmp_path_factory):
    d = tmp_path_factory.mktemp("coast")
    run = run_cmd(["amb-drop", "--cb", "ddcb", "--seed", 1, "--after-drop", T, "--json", d / "s.json",
                   "--save", d / "h.npz", "--quiet"])
    assert run.returncode == 0, run.stderr
    return json.loads((d / "s.json").read_text()), np.load(d / "h.npz", allow_pickle=False)


def test_coast_down_summary_equals_the_full_record(full_record):
    """A coast-down that does not reach until_hz within max_s = T integrates exactly the drop of
    `amb-drop --after-drop T` (same steps), but keeps full-rate rows only for the first 0.3 s and
    the last 0.15 s. amb-drop's keys must still come out equal: their windows lie in the head and
    the tail, and the peak radius survives because each decimation bin keeps its largest-radius
    row. The keys read in the decimated stretch, t_bo and the steady speed ratio (a fit of the
    intermediate race's approach over 0.05 s to the end, on a 1 ms grid interpolated from the rows),
    may move by 0.5 %: the kept row of each bin is the one of largest journal radius, i.e. an
    impact's, where the inner race's speed wobbles by ~0.5 % (measured: 0.2 % on t_bo)."""
    ref, _ = full_record
    drop = run_streamed_drop(load_parameters(), "ddcb", 1, Duration(after_drop_s=None, until_hz=1.0, max_s=T))
    s = drop.summary
    assert ref["t_intermediate_race_spinup_s"] > HEAD_S            # the check below means something
    for key in ("t_intermediate_race_spinup_s", "intermediate_to_inner_speed_ratio"):
        assert s[key] == pytest.approx(ref[key], rel=5e-3)
    for k, v in ref.items():
        if k not in ("wall_s", "t_intermediate_race_spinup_s", "intermediate_to_inner_speed_ratio"):
            assert s[k] == v, k
    # the kept rows are rows of the full record: all of the head and of the last TAIL_S, and in
    # between, per 1 ms bin, the full record's row of largest left journal radius
    _, rec = full_record
    cols = list(rec["columns"])
    full, kept = rec["truth"], drop.result.truth
    t_full = full[:, 0] - float(rec["t_cut"])
    t_kept = kept[:, 0] - drop.result.t_cut
    head, tail = t_full < HEAD_S, t_full >= T - TAIL_S
    np.testing.assert_array_equal(kept[t_kept < HEAD_S], full[head])
    np.testing.assert_array_equal(kept[t_kept >= T - TAIL_S], full[tail])
    mid_kept = kept[(t_kept >= HEAD_S) & (t_kept < T - TAIL_S - CHUNK_S)]
    radius = np.hypot(full[:, cols.index("left_journal_x")], full[:, cols.index("left_journal_y")])
    bins = np.floor((t_full - HEAD_S) * 1e3 + 1e-9)
    for row in mid_kept:
        b = math.floor((row[0] - float(rec["t_cut"]) - HEAD_S) * 1e3 + 1e-9)
        in_bin = np.flatnonzero(bins == b)
        np.testing.assert_array_equal(row, full[in_bin[np.argmax(radius[in_bin])]])
    assert len(mid_kept) == pytest.approx((T - TAIL_S - CHUNK_S - HEAD_S) * 1e3, abs=2)
    assert drop.history_rows < 0.8 * len(full)
    assert drop.metrics["t_until_hz_s"] is None


def test_coast_down_stops_at_until_hz_and_times_it(full_record):
    """until_hz = 199.5 Hz: the time it reports equals the crossing of the full-rate rotor speed
    of the same drop (linear between samples: within one 10 us sample), and the run ends in the
    0.01 s advance where the speed fell below it."""
    _, rec = full_record
    cols = list(rec["columns"])
    t = rec["t"] - float(rec["t_cut"])
    hz = rec["truth"][:, cols.index("rotor_speed")] / (2 * math.pi)
    i = int(np.flatnonzero((t >= 0) & (hz <= 199.5))[0])
    crossing = t[i - 1] + (hz[i - 1] - 199.5) / (hz[i - 1] - hz[i]) * (t[i] - t[i - 1])
    drop = run_streamed_drop(load_parameters(), "ddcb", 1, Duration(after_drop_s=None, until_hz=199.5, max_s=T))
    assert drop.metrics["t_until_hz_s"] == pytest.approx(crossing, abs=1e-5)
    assert crossing <= drop.summary["simulated_s"] <= crossing + 0.01 + 1e-9
    assert drop.summary["rotor_speed_end_hz"] <= 199.5


def test_saved_record_loads_with_plain_np_load(full_record):
    """`amb-drop --save` (issue 19, item 9): every array of the npz reads with np.load as is (no
    pickle, no object arrays). The events are plain columns: their times lie in the record, their
    kinds are named, and on the left catcher bearing - which the summary says was hit - contacts
    and separations alternate (each contact ends in a separation, the last one may still last)."""
    summary, h = full_record
    for name in h.files:
        assert h[name].dtype != object, name
    kinds = h["event_kinds"][h["event_kind"]]
    assert set(kinds) <= set(h["event_kinds"]) and "contact" in set(kinds)
    t = h["t"]
    assert np.all((h["event_t"] >= t[0] - 1e-12) & (h["event_t"] <= t[-1] + 1e-12))
    assert summary["peak_contact_force_left_N"] > 0
    left = (h["event_cb"] == 0) & (h["event_t"] >= float(h["t_cut"]))
    contacts = int(np.count_nonzero(left & (kinds == "contact")))
    separations = int(np.count_nonzero(left & (kinds == "separation")))
    assert contacts >= 1 and contacts - separations in (0, 1), (contacts, separations)
