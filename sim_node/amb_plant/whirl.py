"""Whirl classification of a journal orbit in its catcher bearing (free, bouncing, rolling
contact, forward whirl, backward whirl).

Criterion (stated once, used by amb-campaign and its tests). The orbit is cut into windows of
two rotor revolutions (at most :data:`MAX_WINDOW_S`, so that a slow rotor still gets windows).
Per window, from the journal centre (x, y) at the CB plane, the contact force F_n (eq. 11) and the
rotor angle theta_r:

* contact fraction c: share of the window's samples with F_n > 0;
* whirl ratio lambda = (angle the journal centre travels around the bearing axis) / (angle the
  rotor turns), both unwrapped and signed, so lambda > 0 is whirl in the spin direction. A
  synchronous forward whirl (orbit driven by the unbalance) has lambda = 1; a dry-friction
  backward whirl rolling without slip on the race has lambda = -R_r / c_r (about -47 here).

and the window's class is

* ``free``            c = 0 (no contact in the window),
* ``forward whirl``   c >= :data:`WHIRL_CONTACT` and lambda >= :data:`WHIRL_RATIO_MIN`,
* ``backward whirl``  c >= WHIRL_CONTACT and lambda <= -WHIRL_RATIO_MIN,
* ``rolling contact`` c >= :data:`SUSTAINED_CONTACT` and |lambda| < WHIRL_RATIO_MIN (the journal
  stays in one sector of the race, rolling or rubbing there),
* ``bouncing``        any other window with contact (intermittent impacts: c < WHIRL_CONTACT, or
  WHIRL_CONTACT <= c < SUSTAINED_CONTACT without going round),

i.e. a whirl is contact for most of the window (brief separations allowed: a dry-friction
backward whirl hops off the race now and then and keeps its lambda ~ -R_r/c_r) while the orbit
goes at least half way around the bearing in two rotor revolutions, and it is backward when the
orbit's angular velocity opposes the spin.

The class of a whole drop (per catcher bearing) is ``backward whirl`` if it whirled backward for
at least :data:`DROP_WHIRL_SHARE` of the time after its first contact, else ``forward whirl`` by
the same rule, else the class that took most of that time; ``free`` if it never touched.
Whirls are reported with this precedence, even when they are not the longest phase, because
they are what damages a catcher bearing.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

FREE = "free"
BOUNCING = "bouncing"
ROLLING = "rolling contact"
FORWARD = "forward whirl"
BACKWARD = "backward whirl"
WHIRL_CLASSES = (FREE, BOUNCING, ROLLING, FORWARD, BACKWARD)

#: contact fraction of a window from which the contact counts as sustained (rolling contact)
SUSTAINED_CONTACT = 0.9
#: contact fraction of a window from which an orbit going round (|lambda| >= WHIRL_RATIO_MIN) is a
#: whirl: more than half the window on the race, so the journal's travel is rolling/rubbing on it
#: and not flight across the clearance (a bounce across and back has lambda ~ 0 over two revolutions)
WHIRL_CONTACT = 0.5
#: |whirl ratio| from which sustained contact is a whirl (half an orbit in two revolutions)
WHIRL_RATIO_MIN = 0.25
#: window length in rotor revolutions
WINDOW_REVOLUTIONS = 2.0
#: longest window (s), for a slow or stopped rotor
MAX_WINDOW_S = 0.25
#: share of the time after the first contact that a whirl needs to classify the whole drop
DROP_WHIRL_SHARE = 0.10


@dataclass(frozen=True)
class Window:
    """One classified window: start and end time (s), contact fraction, whirl ratio, class."""

    t0: float
    t1: float
    contact_fraction: float
    whirl_ratio: float
    kind: str

    @property
    def duration(self) -> float:
        return self.t1 - self.t0


def classify_window(contact_fraction: float, whirl_ratio: float) -> str:
    """The class of one window from its contact fraction and whirl ratio (module docstring)."""
    if contact_fraction <= 0.0:
        return FREE
    if contact_fraction >= WHIRL_CONTACT and math.isfinite(whirl_ratio) and abs(whirl_ratio) >= WHIRL_RATIO_MIN:
        return FORWARD if whirl_ratio > 0.0 else BACKWARD
    return ROLLING if contact_fraction >= SUSTAINED_CONTACT else BOUNCING


def _wrap(angle):
    """Angles wrapped into [-pi, pi)."""
    return np.mod(angle + math.pi, 2.0 * math.pi) - math.pi


class WhirlClassifier:
    """Streaming classifier: :meth:`feed` chunks of one orbit in time order, then :meth:`finish`.

    Works on any number of chunks with constant memory (one accumulating window plus the list of
    closed windows, one entry per two revolutions). Samples must be dense enough that the orbit
    angle moves less than pi between two of them (true at the plant's 100 kHz output grid for
    whirl frequencies below 50 kHz).
    """

    def __init__(self, window_revolutions: float = WINDOW_REVOLUTIONS, max_window_s: float = MAX_WINDOW_S):
        self.window_angle = 2.0 * math.pi * window_revolutions
        self.max_window_s = max_window_s
        self.windows: list[Window] = []
        self._last = None           # (t, phi) of the last sample seen
        self._last_theta = None
        self._reset(None, None)

    def _reset(self, t0, theta0):
        self._t0 = t0
        self._theta0 = theta0
        self._dphi = 0.0
        self._n = 0
        self._n_contact = 0

    def feed(self, t, x, y, normal_force, rotor_angle) -> None:
        """Add samples: times (s), journal centre (m), contact force F_n (N), rotor angle (rad).

        A window ends at the first sample where the rotor has turned WINDOW_REVOLUTIONS since
        the window's first sample (or MAX_WINDOW_S has passed), measured from that sample's
        time and angle, so where the chunks are cut does not change the windows."""
        t = np.asarray(t, dtype=float)
        if t.size == 0:
            return
        phi = np.arctan2(np.asarray(y, dtype=float), np.asarray(x, dtype=float))
        theta = np.asarray(rotor_angle, dtype=float)
        contact = np.asarray(normal_force, dtype=float) > 0.0
        if self._last is None:
            # the first sample opens the first window; intervals start from it
            self._last = (float(t[0]), float(phi[0]))
            self._reset(float(t[0]), float(theta[0]))
            t, phi, theta, contact = t[1:], phi[1:], theta[1:], contact[1:]
            if t.size == 0:
                return
        dphi = _wrap(np.diff(phi, prepend=self._last[1]))
        self._last = (float(t[-1]), float(phi[-1]))
        self._last_theta = float(theta[-1])
        n = t.size
        i = 0
        while i < n:
            close = np.flatnonzero((np.abs(theta[i:] - self._theta0) >= self.window_angle)
                                   | (t[i:] - self._t0 >= self.max_window_s))
            j = n if close.size == 0 else i + int(close[0]) + 1
            self._dphi += float(np.sum(dphi[i:j]))
            self._n += j - i
            self._n_contact += int(np.count_nonzero(contact[i:j]))
            if close.size:
                self._close(float(t[j - 1]), float(theta[j - 1]))
            i = j

    def _close(self, t1: float, theta1: float) -> None:
        if self._n == 0:
            return
        c = self._n_contact / self._n
        turned = theta1 - self._theta0
        ratio = self._dphi / turned if turned != 0.0 else math.nan
        self.windows.append(Window(self._t0, t1, c, ratio, classify_window(c, ratio)))
        self._reset(t1, theta1)

    def finish(self) -> list[Window]:
        """Close the last (partial) window and return all windows."""
        if self._last is not None and self._n:
            self._close(self._last[0], self._last_theta)
        return self.windows

    def summary(self) -> dict:
        """``{"class", "time_s": {class: seconds}, "first_contact_s"}`` over the windows so far."""
        return summarise_windows(self.windows)


def summarise_windows(windows) -> dict:
    """Class of the drop and time per class (module docstring's rule)."""
    time_s = {k: 0.0 for k in WHIRL_CLASSES}
    first = next((w for w in windows if w.kind != FREE), None)
    if first is None:
        return {"class": FREE, "time_s": time_s, "first_contact_s": None}
    after = [w for w in windows if w.t0 >= first.t0]
    for w in after:
        time_s[w.kind] += w.duration
    total = sum(time_s.values())
    if total > 0 and time_s[BACKWARD] >= DROP_WHIRL_SHARE * total:
        kind = BACKWARD
    elif total > 0 and time_s[FORWARD] >= DROP_WHIRL_SHARE * total:
        kind = FORWARD
    else:
        kind = max((ROLLING, BOUNCING, FREE), key=lambda k: time_s[k])
    return {"class": kind, "time_s": time_s, "first_contact_s": first.t0}


def classify_orbit(t, x, y, normal_force, rotor_angle) -> dict:
    """Whole-record convenience: the summary of :class:`WhirlClassifier` plus its windows."""
    c = WhirlClassifier()
    c.feed(t, x, y, normal_force, rotor_angle)
    windows = c.finish()
    out = summarise_windows(windows)
    out["windows"] = windows
    return out
