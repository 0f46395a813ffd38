"""controller_node's fail/restore state machine across a plant restart, sample by sample, in process.

The node is built in this process on a private domain (no plant, no other node): the test feeds it
sensor samples through ``ControllerNode.handle`` (what its loop does with each message) and calls
the restore/fail handlers the way the service thread does, so every ordering of samples and
requests is set by the test, not by a scheduler.

The contract (docs/FAULTS.md, "sim_node SIGKILLed"; docs/bench.md, services and rule 4 of the
lockstep rules): a sample index lower than the last one is a new plant session - the controller
resets (an armed cut is dropped, power on) and the rotor levitates; restore answers once the rotor
is levitated, ``already levitated`` when it was. What the controller knows of the rotor is the
samples it gets: a plant that has stopped sending them (killed) shows no rotor at all, and a
restarted plant's rotor is levitated only once its own samples say so.
"""
from __future__ import annotations

import math

import pytest

from controller_node.trigger_server import Wait

WHIRL_M = 12e-6          # orbit radius of the synthetic levitated rotor (the bench's ~12 um whirl)


@pytest.fixture()
def controller(domain):
    """controller_node's ControllerNode in this process, on a private domain; its executor never runs."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from controller_node.node import ControllerNode
    ctx = Context()
    rclpy.init(context=ctx, domain_id=domain.id)
    node = Node("controller_node", namespace="amb", context=ctx)
    app = ControllerNode(node)
    yield app
    app.close()
    app.inbox.close()
    node.destroy_node()
    rclpy.shutdown(context=ctx)


def feed(app, k0, n, radius=WHIRL_M):
    """Samples k0 .. k0 + n - 1 of a rotor whirling at the running speed (both probe planes alike)."""
    core = app.core
    ts, w = core.sample_time, app.params.rotor.spin_speed
    reply = None
    for k in range(k0, k0 + n):
        t = k * ts
        x, y = radius * math.cos(w * t), radius * math.sin(w * t)
        volts = [(d + core.offset) * core.sensitivity for d in (x, y, x, y)]
        reply = app.handle([float(k), t, *volts])
        assert reply is not None and int(reply[0]) == k
    return reply


def window_samples(app) -> int:
    """Samples the levitation monitor needs before it can call the rotor levitated (its window)."""
    c = app.core.monitor.criteria
    return int(round(c.window / app.core.sample_time))


def restore(app):
    from std_srvs.srv import Trigger
    return app.services._on_restore(Trigger.Request())


def fail(app):
    from std_srvs.srv import Trigger
    return app.services._on_fail(Trigger.Request())


def levitated_session(app) -> int:
    """A first plant session, run until restore says levitated; returns the samples it ran."""
    n = 3 * window_samples(app)
    feed(app, 0, n)
    answer = restore(app)
    if isinstance(answer, Wait):
        feed(app, n, 1)
        assert answer.condition()
        answer = answer.finish(True)
    assert answer.success and "levitated" in answer.message, answer.message
    return n + 1


def test_restore_after_the_plant_was_killed_is_answered_by_the_new_session_not_the_dead_one(controller):
    app = controller
    old = levitated_session(app)
    # the plant is killed: no more samples. restore now has no rotor to report on
    answer = restore(app)
    assert isinstance(answer, Wait), f"answered from the dead plant's samples: {answer.message}"
    assert not answer.condition()
    timed_out = answer.finish(False)
    assert not timed_out.success and "no sensor sample since the request" in timed_out.message, timed_out.message

    # sim_node started again: a new session (k back to 0). Not levitated before its own samples show it
    win = window_samples(app)
    feed(app, 0, win - 1)
    assert app.stats["sessions"] == 1
    assert not answer.condition(), "levitated before the new session's samples span the monitor's window"
    feed(app, win - 1, win + 1)
    assert answer.condition()
    done = answer.finish(True)
    assert done.success and done.message.startswith("levitated at t="), done.message
    t_lev = float(done.message.split("t=")[1].split(" ")[0])
    assert 0.0 < t_lev <= (2 * win) * app.core.sample_time, (done.message, old)


def test_cut_armed_while_the_plant_was_dead_restore_then_restart_levitates_without_a_cut(controller):
    """The CI path: fail while no plant runs (armed), restore before the restarted plant's first
    sample, then the new session: no cut, levitated, and the answer names the new session's times."""
    app = controller
    old = levitated_session(app)
    t_dead = app.core.last_t
    armed = fail(app)
    assert isinstance(armed, Wait) and not armed.condition()
    assert "no sensor samples arriving?" in armed.finish(False).message
    assert app.core.state == "armed"

    answer = restore(app)
    assert isinstance(answer, Wait) and not answer.condition()
    assert app.core.state == "energised"

    win = window_samples(app)
    feed(app, 0, 3 * win)                      # the whirl is locked: an armed cut would fire in here
    assert app.core.state == "energised" and app.core.cut_k is None
    assert answer.condition()
    done = answer.finish(True)
    assert done.success and done.message.startswith("levitated at t="), done.message
    assert f"{t_dead:.6f}" not in done.message, \
        f"the answer names the dead session's t={t_dead:.6f} s as if the new rotor was powered then: {done.message}"
    assert old > 0


def test_restore_during_the_first_samples_of_a_new_session_waits_for_its_levitation(controller):
    app = controller
    levitated_session(app)
    win = window_samples(app)
    for first in (1, 3, 8):                     # restore after the new session's first samples
        feed(app, 0, first)
        answer = restore(app)
        assert isinstance(answer, Wait) and not answer.condition()
        feed(app, first, win - 1 - first)
        assert not answer.condition()
        feed(app, win - 1, win + 1)
        assert answer.condition()
        assert answer.finish(True).message.startswith("levitated at t=")


def test_already_levitated_is_said_once_a_sample_after_the_request_shows_it(controller):
    app = controller
    n = levitated_session(app)
    answer = restore(app)
    assert isinstance(answer, Wait) and not answer.condition()
    feed(app, n, 1)
    assert answer.condition()
    message = answer.finish(True).message
    assert message.startswith("already levitated (power on"), message
