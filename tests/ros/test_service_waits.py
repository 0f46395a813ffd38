"""fail and restore wait (for the cut, for levitation) without holding the node's executor: while
two such calls are pending, the controller's parameter services and its 1 Hz /diagnostics go on.

Before, both waits slept in the service callbacks on the node's two-thread executor, so two
pending calls took both threads: `ros2 param get` and /diagnostics stalled until the calls
timed out (issue 13, item 8). Here the controller runs without a plant, so neither call can
succeed: fail waits its fail_timeout_s for a cut, restore its restore_timeout_s for levitation.
"""
from __future__ import annotations

import time

from _graph import STARTUP_S

# fail_timeout_s and restore_timeout_s: both calls pending this long. What has to happen inside it:
# the 1 s settling sleep, one get_parameters answer (ms) and two 1 Hz statuses (<= ~2 s): 6 s leaves
# ~3 s of margin for a loaded machine (it was 8 s; the claim does not depend on the value)
WAIT_S = 6.0
CONTROLLER_STATUS = "amb/controller_node: loop"


def _statuses(observer):
    with observer.lock:
        msgs = list(observer.diagnostics)
    return [s for m in msgs for s in m.status if s.name == CONTROLLER_STATUS]


def test_parameters_and_diagnostics_answer_while_fail_and_restore_are_pending(domain, observer, start_bench):
    from rcl_interfaces.srv import GetParameters
    from std_srvs.srv import Trigger

    start_bench({"controller_node.fail_timeout_s": WAIT_S, "controller_node.restore_timeout_s": WAIT_S},
                nodes=("controller_node",))
    node = observer.node
    get = node.create_client(GetParameters, "/amb/controller_node/get_parameters")
    fail = node.create_client(Trigger, "/amb/fail")
    restore = node.create_client(Trigger, "/amb/restore")
    for c in (get, fail, restore):
        assert c.wait_for_service(timeout_sec=STARTUP_S)
    observer.wait_for(lambda: len(_statuses(observer)) > 0, 30, "the controller's first status")

    t0 = time.monotonic()
    pending = [fail.call_async(Trigger.Request()), restore.call_async(Trigger.Request())]
    time.sleep(1.0)                 # both requests are in the controller and waiting
    assert not any(f.done() for f in pending), "both calls are still waiting"
    n_status = len(_statuses(observer))

    # parameters answer while both are pending
    answer = get.call_async(GetParameters.Request(names=["fail_timeout_s", "kp"]))
    observer.wait_for(lambda: answer.done() or all(f.done() for f in pending), 2 * WAIT_S, "an answer")
    assert answer.done() and not all(f.done() for f in pending), \
        "get_parameters answered only after the fail/restore calls ended"
    values = answer.result().values
    assert values[0].double_value == WAIT_S and values[1].double_value == 2.3
    # and so does /diagnostics (1 Hz): two more statuses before the calls end
    observer.wait_for(lambda: len(_statuses(observer)) >= n_status + 2 or all(f.done() for f in pending),
                      2 * WAIT_S, "diagnostics")
    assert len(_statuses(observer)) >= n_status + 2 and not all(f.done() for f in pending), \
        "/diagnostics stalled while the fail/restore calls were pending"

    # the calls answer as before, once their timeouts pass
    observer.wait_for(lambda: all(f.done() for f in pending), 3 * WAIT_S, "the fail and restore answers")
    waited = time.monotonic() - t0
    r_fail, r_restore = (f.result() for f in pending)
    assert not r_fail.success and f"did not happen within {WAIT_S:g} s" in r_fail.message, r_fail.message
    assert not r_restore.success and f"not levitated within {WAIT_S:g} s" in r_restore.message, r_restore.message
    assert waited >= WAIT_S, "each call waited its timeout"
