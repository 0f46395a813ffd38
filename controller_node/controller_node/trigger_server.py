"""std_srvs/Trigger services whose answers wait for a condition, served off the node's executor.

fail answers once the power is cut, restore once the rotor is levitated: seconds of wall time.
Waiting inside an executor callback holds one of the node's executor threads per pending call,
and two pending calls stalled the node's parameter services and its /diagnostics timer. Here a
thread of its own takes the requests (the services are in a callback group no executor runs, as
amb_ros.lockstep.Inbox does for the loop topics), asks the handler, and either answers at once or
keeps the call pending - polling its condition every :data:`POLL_S` - until the condition holds
or its timeout passes, then answers with ``Service.send_response``. Any number of calls can wait;
the executor never does.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Callable

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from std_srvs.srv import Trigger

from amb_ros.lockstep import NotExecuted

#: wall seconds between two looks at a pending call's condition (the old sleep loop's 2 ms)
POLL_S = 0.002
#: wall seconds the thread waits for a request when no call is pending (how soon close() returns)
IDLE_S = 0.05


@dataclass
class Wait:
    """A handler's answer for later: ``finish(True)`` once ``condition()`` holds, ``finish(False)``
    after ``timeout`` wall seconds; both return the Trigger response."""

    condition: Callable[[], bool]
    timeout: float
    finish: Callable[[bool], Trigger.Response]


@dataclass
class _Pending:
    service: object
    header: object
    wait: Wait
    deadline: float


def _not_called(request, response):          # the executor never runs these services
    return response


class TriggerServer:
    """Trigger services ``{name: handler}`` on ``node``; ``handler(request)`` returns a
    Trigger.Response (answered at once) or a :class:`Wait`. :meth:`close` before the node goes."""

    def __init__(self, node, handlers: dict):
        self.node = node
        group = NotExecuted()
        self._services = [(node.create_service(Trigger, name, _not_called, callback_group=group), handler)
                          for name, handler in handlers.items()]
        self._wait_set = _rclpy.WaitSet(0, 0, 0, 0, len(self._services), 0, node.context.handle)
        self._pending: list[_Pending] = []
        self._stopped = False
        self._thread = threading.Thread(target=self._serve, name="trigger-services", daemon=True)
        self._thread.start()

    def pending(self) -> int:
        return len(self._pending)

    def _serve(self):
        ws = self._wait_set
        while not self._stopped:
            ws.clear_entities()
            for srv, _ in self._services:
                ws.add_service(srv.handle)
            ws.wait(int((POLL_S if self._pending else IDLE_S) * 1e9))
            if self._stopped:
                break
            for srv, handler in self._services:
                self._take(srv, handler)
            now = time.monotonic()
            for p in list(self._pending):
                done = self._guarded(p.wait.condition, False)
                if done or now >= p.deadline:
                    self._pending.remove(p)
                    self._answer(p.service, p.header, lambda: p.wait.finish(done))

    def _take(self, srv, handler):
        while True:
            with srv.handle:
                taken = srv.handle.service_take_request(Trigger.Request)
            if taken is None or taken[1] is None:
                return
            request, header = taken
            out = self._guarded(lambda: handler(request), None)
            if isinstance(out, Wait):
                self._pending.append(_Pending(srv, header, out, time.monotonic() + out.timeout))
            else:
                self._answer(srv, header, lambda: out)

    def _guarded(self, fn, default):
        try:
            return fn()
        except Exception as exc:          # a handler's bug must not end the service thread
            self.node.get_logger().error(f"fail/restore handler raised {type(exc).__name__}: {exc}")
            return default

    def _answer(self, srv, header, make):
        response = self._guarded(make, None)
        if response is None:
            response = Trigger.Response(success=False, message="internal error in the service handler (see log)")
        try:
            srv.send_response(response, header)
        except Exception as exc:          # the client left, or the node is going down
            self.node.get_logger().warn(f"could not answer {srv.srv_name}: {exc}")

    def close(self) -> None:
        """Stop the thread, answer calls still pending (success false: shutting down), free the wait set."""
        self._stopped = True
        self._thread.join(timeout=2.0)
        for p in self._pending:
            self._answer(p.service, p.header, lambda: Trigger.Response(
                success=False, message=f"{self.node.get_name()} is shutting down"))
        self._pending.clear()
        if self._wait_set is not None:
            self._wait_set.destroy_when_not_in_use()
            self._wait_set = None
