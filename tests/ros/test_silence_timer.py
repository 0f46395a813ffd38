"""amb_ros.lockstep.SilenceTimer: the plant's controller timeout counts the controller's silence, not
the plant's own stalls (issue 19 item 1). A fake clock plays the waits; the expected numbers are
sums of the waits asked for, counted by hand."""
from __future__ import annotations

import pytest

from amb_ros.lockstep import SilenceTimer


class FakeClock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def _wait(timer, clock, extra=0.0):
    """One wait of the timer's slice that returns ``extra`` s later than asked."""
    asked = timer.next_wait()
    clock.t += asked + extra
    timer.waited(asked)
    return asked


def test_a_controller_that_never_answers_expires_after_the_timeout():
    clock = FakeClock()
    timer = SilenceTimer(1.0, clock)
    slices = 0
    while not timer.expired:
        _wait(timer, clock)
        slices += 1
    assert slices == round(1.0 / SilenceTimer.SLICE_S)
    assert timer.silent == pytest.approx(1.0) and timer.stalled == 0.0


def test_a_stall_of_the_waiting_process_is_not_silence():
    clock = FakeClock()
    timer = SilenceTimer(1.0, clock)
    asked = _wait(timer, clock, extra=5.0)                  # stopped for 5 s in one wait
    assert not timer.expired
    assert timer.silent == pytest.approx(asked + SilenceTimer.LATE_S)
    assert timer.stalled == pytest.approx(5.0 - SilenceTimer.LATE_S)
    # the rest of the timeout still runs out for a controller that stays silent
    while not timer.expired:
        _wait(timer, clock)
    assert clock.t - 100.0 == pytest.approx(1.0 + 5.0 - SilenceTimer.LATE_S)


def test_ordinary_lateness_counts_in_full():
    """Wakes LATE_S/2 late: every wall second of the wait is silence (nothing left out), so the
    timeout passes after 0.3 s of wall time plus the lateness of the last wake."""
    clock = FakeClock()
    timer = SilenceTimer(0.3, clock)
    late = 0.5 * SilenceTimer.LATE_S
    while not timer.expired:
        _wait(timer, clock, extra=late)
    assert timer.stalled == 0.0
    assert timer.silent == pytest.approx(clock.t - 100.0)
    # five full slices of 0.055 s (0.275 s), then the 0.025 s left + late
    assert clock.t - 100.0 == pytest.approx(5 * (SilenceTimer.SLICE_S + late) + (0.3 - 5 * (SilenceTimer.SLICE_S + late))
                                            + late)
