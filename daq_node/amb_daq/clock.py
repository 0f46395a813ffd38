"""The bench's time as a recorder and the live view read it: only the bench's own time moves it.

sim_node is the bench's only clock: ``/clock``, its truth rows (``/amb/truth/signals``,
``/amb/truth/loop``, one row per control sample) and its probe samples (``/amb/sensor_voltage``)
carry the plant's sim time t (s). Every other
stamp is only a label of its message: a ``/diagnostics`` status stamped with wall time by a node
without ``use_sim_time`` (a user's HIL controller, a tool) would otherwise move the clock ~1.8e9 s
ahead, so that every later power cut looks older than the pre-trigger ring (issue 19 item 3).

:class:`BenchClock` is the one rule daq_node's recorder (:class:`amb_daq.session.DaqSession`) and
the live view (:class:`amb_daq.live_view.LiveView`) share: the clock topics move it; a message of
another topic is filed at its own stamp while that stamp is at most ``lead`` ahead of the clock
(topics arrive in their own order: the plant publishes an event or a joint state of sample k
before the truth batch holding k), else it is a *foreign* stamp: filed at the clock's time and
counted (``foreign``, reported on /diagnostics).
"""
from __future__ import annotations

#: topics whose time is the bench's own: sim_node's /clock, truth rows and probe samples
CLOCK_TOPICS = frozenset({"/clock", "/amb/truth/signals", "/amb/truth/loop", "/amb/sensor_voltage"})


class BenchClock:
    """Sim time (ns) of the bench as its clock topics carry it, and the stamps it refused."""

    def __init__(self, now_ns: int | None = None):
        self.now_ns = now_ns          # None: no clock message yet
        self.foreign = 0              # messages whose stamp ran ahead of the clock by more than lead
        self.last_foreign = ""        # the latest of them: "topic t=... s (clock t=... s)"

    def place(self, topic: str, t_ns: int, lead_ns: int) -> int | None:
        """The sim time (ns) to file a message of ``topic`` stamped ``t_ns`` under.

        A clock topic moves the clock (never back) and keeps its stamp. Another topic keeps its
        stamp unless it is more than ``lead_ns`` ahead of the clock: then it is counted as foreign
        and filed at the clock's time. Before the first clock message nothing can be judged: None
        (the caller has no bench time to file it under).
        """
        if topic in CLOCK_TOPICS:
            if self.now_ns is None or t_ns > self.now_ns:
                self.now_ns = t_ns
            return t_ns
        if self.now_ns is None:
            return None
        if t_ns > self.now_ns + lead_ns:
            self.foreign += 1
            self.last_foreign = f"{topic} t={t_ns * 1e-9:.6f} s (clock t={self.now_ns * 1e-9:.6f} s)"
            return self.now_ns
        return t_ns

    def is_foreign(self, t_ns: int, lead_ns: int) -> bool:
        """Whether a time the bench's own messages name (an event's t) is ahead of the clock by more
        than ``lead_ns``: not the plant's (False before the first clock message)."""
        return self.now_ns is not None and t_ns > self.now_ns + lead_ns
