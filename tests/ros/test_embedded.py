"""The embedded placement: the same controller code inside sim_node, same services, same answers."""
from __future__ import annotations

from amb_plant.truth import TRUTH_COLUMNS
from _graph import orbit_radius
from conftest import assert_alive


def test_embedded_placement_levitates_fails_and_restores(params, observer, start_bench):
    b = start_bench({"sim_node.controller_placement": "embedded"}, nodes=("sim_node",))
    ok, message = observer.trigger("restore")       # power on from the start: answers once settled
    assert ok and message.startswith(("already levitated", "levitated at t=")), message
    ok, message = observer.trigger("fail")
    assert ok and message.startswith("power cut at t="), message
    t_cut = float(message.split("t=")[1].split()[0])
    ok, message = observer.trigger("fail")
    assert not ok and "already failed" in message
    observer.wait_sim_time(t_cut + 0.03)
    kinds = observer.kinds()
    assert "power_cut" in kinds and "contact" in kinds
    ok, message = observer.trigger("restore")
    assert ok and message.startswith("levitated at t="), message
    t_lev = float(message.split("t=")[1].split()[0])
    observer.wait_sim_time(t_lev + 0.002)
    rows = observer.rows()
    recent = rows[rows[:, 0] >= t_lev - 0.01]
    for cb in ("left", "right"):
        assert orbit_radius(recent, TRUTH_COLUMNS, cb).max() < 0.3 * params.radial_clearance
    assert_alive(b)


def test_immediate_cut_when_configured(params, observer, start_bench):
    start_bench({"controller_node.immediate_cut": True})
    ok, message = observer.trigger("restore")
    assert ok, message
    ok, message = observer.trigger("fail")
    assert ok and "immediate cut" in message, message
    t_cut = float(message.split("t=")[1].split()[0])
    t_req = float(message.split("requested at t=")[1].split()[0].rstrip(")"))
    ts = 1.0 / params.controller.sample_rate
    assert 0.0 < t_cut - t_req <= 2.5 * ts, "cut at the next sample, not at the lowest point"
