"""Someone else's controller that speaks the two loop topics levitates the rotor too."""
from __future__ import annotations

import numpy as np

from amb_plant.truth import TRUTH_COLUMNS
from _graph import STARTUP_S, orbit_radius
from _mini_controller import MiniController

C = {n: i for i, n in enumerate(TRUTH_COLUMNS)}
RATE = 20000.0          # the contract allows any rate both sides agree on; lower keeps this short
DURATION = 0.08


def test_a_foreign_controller_levitates_the_rotor(params, observer, start_bench):
    ctrl = MiniController(observer.node, 1.0 / RATE)
    b = start_bench({"sim_node.sample_rate_hz": RATE, "sim_node.duration_s": DURATION,
                     "sim_node.startup_subscribers": 1}, nodes=("sim_node",))   # all rows seen from k = 0
    observer.wait_for(lambda: b.procs["sim_node"].poll() is not None, STARTUP_S, "sim_node to finish")
    assert b.procs["sim_node"].poll() == 0, b.procs["sim_node"].last_error()
    observer.wait_sim_time(DURATION - 1.0 / RATE, timeout=30)
    rows = observer.rows()
    n = int(round(DURATION * RATE))
    assert rows.shape[0] == n and ctrl.answered >= n
    late = rows[rows[:, C["t"]] >= DURATION - 0.02]
    clearance = params.radial_clearance
    for cb in ("left", "right"):
        r = orbit_radius(late, TRUTH_COLUMNS, cb)
        assert r.max() < 0.3 * clearance
        assert np.all(rows[:, C[f"{cb}_normal_force"]] == 0.0), "never touched the catcher bearing"
    assert "power_cut" not in observer.kinds()
    # its currents reached the magnets: the AMB forces carry the weight (m g / 2 per axis and bearing)
    weight = params.rotor.mass * params.gravity.gx / 2
    amb = late[:, [C["amb_force_x1"], C["amb_force_x2"]]].mean(axis=0)
    assert np.all(np.abs(amb - weight) < 0.5 * weight)
