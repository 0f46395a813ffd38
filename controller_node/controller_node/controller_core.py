"""The controller as one ROS-free object, run by both placements.

* hardware-in-the-loop: ``controller_node`` feeds it the samples it receives on
  ``/amb/sensor_voltage`` and publishes its replies on ``/amb/control_current``;
* embedded (the gz_ros2_control pattern): ``sim_node`` with ``controller_placement: embedded``
  calls it in the plant's process, for fast runs and parameter sweeps.

It is ``amb_control``'s discrete PID (or a controller from a file, ``amb_control.lti``) and power
relay (the code ``amb_plant.scenario`` runs) plus what a bench controller needs around them: the
fail/restore state machine and a levitation monitor on the probe signals. It is not thread-safe
by itself: callers hold :attr:`lock`.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass

import numpy as np

from amb_control import DiscretePid, PidGains, PowerRelay, static_control_current
from amb_control.lti import LtiController, LtiDesign, check_sample_time

#: PidGains fields a controller from a file uses (its law replaces Kp, Ki, Kd, tau_d and G_a)
FILE_LAW_FIELDS = ("setpoint", "current_limit")


@dataclass
class LevitationCriteria:
    """The rotor counts as levitated when, over the last ``window`` seconds of sim time, the orbit
    radius at both probe planes stays below ``fraction`` x the catcher clearance (m) and the
    peak radius of the two halves of the window differs by less than ``settle`` x clearance."""

    clearance: float
    fraction: float = 0.3
    window: float = 0.02
    settle: float = 0.05


class LevitationMonitor:
    """Tracks the orbit radius at the probe planes, sample by sample (constant work per sample)."""

    def __init__(self, criteria: LevitationCriteria, sample_time: float):
        self.criteria = criteria
        self.sample_time = sample_time
        self.reset()

    def reset(self) -> None:
        half = max(1, int(round(0.5 * self.criteria.window / self.sample_time)))
        self._half = half
        self._count = 0
        self._peak = 0.0
        self._peaks: list[float] = []       # peaks of the completed half windows (last two)
        self.levitated = False
        self.since: float | None = None     # sim time it became levitated
        self.last_radius = math.nan

    def update(self, t: float, disp) -> bool:
        r = max(math.hypot(disp[0], disp[1]), math.hypot(disp[2], disp[3]))
        self.last_radius = r
        if r > self._peak:
            self._peak = r
        self._count += 1
        if self._count >= self._half:
            self._peaks.append(self._peak)
            if len(self._peaks) > 2:
                del self._peaks[0]
            self._count = 0
            self._peak = 0.0
            c = self.criteria
            ok = (len(self._peaks) == 2 and max(self._peaks) <= c.fraction * c.clearance
                  and abs(self._peaks[0] - self._peaks[1]) <= c.settle * c.clearance)
            if ok and not self.levitated:
                self.since = t
            self.levitated = ok
            if not ok:
                self.since = None
        return self.levitated


@dataclass(frozen=True)
class RestoreRequest:
    """One restore call as the core took it (:meth:`ControllerCore.request_restore`).

    ``powered_on``: the power was off or a cut armed, and the call switched it on; ``was_levitated``:
    the power was on and the last samples showed a levitated rotor; ``samples`` and ``session``:
    :attr:`ControllerCore.samples` and :attr:`ControllerCore.sessions` at the call; ``t``: the sim
    time of the last sample before it."""

    powered_on: bool
    was_levitated: bool
    samples: int
    session: int
    t: float


class ControllerCore:
    """Control law + amplifier + relay + levitation monitor for the four axes (x1, y1, x2, y2).

    The law is the paper's PID (``gains``), or with ``design`` (an :class:`amb_control.lti.LtiDesign`
    from a controller file) that law, saturated at ``gains.current_limit`` around ``gains.setpoint``.
    """

    def __init__(self, params, sample_rate: float | None = None, immediate_cut: bool = False,
                 criteria: LevitationCriteria | None = None, preload: bool = True, gains: PidGains | None = None,
                 design: LtiDesign | None = None):
        self.params = params
        self.gains = (gains or PidGains.from_params(params, sample_rate)).validated()
        self.sample_time = self.gains.sample_time
        self.design = design
        if design is not None:
            check_sample_time(design, self.sample_time)     # ControllerFileError (a ValueError), one line
            self.law = LtiController(design, self.gains.setpoint, self.gains.current_limit)
        else:
            self.law = DiscretePid(self.gains)
        self.relay = PowerRelay.from_params(params, self.gains, immediate_cut)
        self.sensitivity = params.probe.sensitivity
        self.offset = 0.5 * params.amb.air_gap
        self.preload = preload
        self.static_current = static_control_current(params)
        self.monitor = LevitationMonitor(criteria or LevitationCriteria(params.radial_clearance), self.sample_time)
        self.lock = threading.RLock()
        self.cut_k: int | None = None
        self.restored_at: float | None = None
        self.last_k: int | None = None
        self.last_t = math.nan
        self.samples = 0                # samples stepped, all sessions
        self.sessions = 0               # new plant sessions since the first (:meth:`new_session`)
        self.auto_fail_at: float | None = None     # sim time of a scripted fail request (sweeps, bench)
        self._auto_fired = False
        self.reset()

    # ---- state ----------------------------------------------------------------------
    def reset(self) -> None:
        """A new session (a plant that starts centred): PID pre-loaded, power on."""
        self.law.reset(self.static_current if self.preload else None)
        self.relay.restore()
        self.monitor.reset()
        self.cut_k = None
        self.last_k = None
        self._auto_fired = False

    def new_session(self) -> None:
        """The plant restarted (its sample index went back): :meth:`reset`, counted in :attr:`sessions`."""
        self.sessions += 1
        self.reset()

    @property
    def pid(self):
        """The control law (the name of the days when it was always the PID)."""
        return self.law

    @property
    def kind(self) -> str:
        return "pid" if self.design is None else self.design.kind

    def describe(self) -> str:
        g = self.gains
        if self.design is None:
            return (f"PID Kp={g.kp:g} Ki={g.ki:g} Kd={g.kd:g} tau_d={g.tau_d:g} s, G_a={g.amplifier_gain:g} A/V, "
                    f"|i_c| <= {g.current_limit:g} A")
        return f"{self.design.summary()}, |i_c| <= {g.current_limit:g} A"

    def set_gains(self, **changes) -> None:
        """Change PID/amplifier constants bumplessly; raises ValueError naming a bad value.

        A controller from a file takes only ``setpoint`` and ``current_limit``.
        """
        if self.design is not None:
            bad = sorted(set(changes) - set(FILE_LAW_FIELDS))
            if bad:
                raise ValueError(f"{bad[0]} does not apply: the controller is a {self.design.kind} from "
                                 f"{self.design.source} (only setpoint and current_limit change)")
        self.gains = self.gains.with_changes(**changes)
        if self.design is None:
            self.law.set_gains(self.gains)
        else:
            self.law.set_limits(self.gains.setpoint, self.gains.current_limit)
        self.relay.gains = self.gains          # the barycentre's lead follows the running gains

    def set_criteria(self, **changes) -> None:
        for name, value in changes.items():
            setattr(self.monitor.criteria, name, value)
        self.monitor.reset()

    @property
    def state(self) -> str:
        """'energised', 'armed' or 'cut' (the relay's internal 'cut_next' reads 'armed')."""
        return "armed" if self.relay.state == "cut_next" else self.relay.state

    # ---- one sample -----------------------------------------------------------------
    def displacement(self, volts) -> np.ndarray:
        """Eq. 1 inverted: probe volts -> displacement at the probe planes (m)."""
        return np.asarray(volts, dtype=float) / self.sensitivity - self.offset

    def step(self, k: int, t: float, volts) -> tuple[np.ndarray, np.ndarray]:
        """Sample k at sim time t: probe volts -> (control currents A, power switches)."""
        if self.auto_fail_at is not None and t >= self.auto_fail_at and not self._auto_fired:
            self._auto_fired = True
            self.relay.request_cut()
        current = self.law.update(volts)
        disp = self.displacement(volts)
        if self.relay.observe(t, disp):
            self.cut_k = k
        self.monitor.update(t, disp)
        self.last_k = k
        self.last_t = t
        self.samples += 1
        return current, self.relay.zeta

    # ---- fail / restore -------------------------------------------------------------
    def request_cut(self, immediate: bool | None = None) -> str:
        """'armed' or 'already' (see :class:`amb_control.PowerRelay`)."""
        return self.relay.request_cut(immediate)

    def restore(self, t: float | None = None) -> None:
        """Power on again with the law pre-loaded: the rotor lifts off the catcher bearings."""
        self.law.reset(self.static_current if self.preload else None)
        self.relay.restore()
        self.monitor.reset()
        self.cut_k = None
        self.restored_at = self.last_t if t is None else t

    def request_restore(self) -> RestoreRequest:
        """A restore call: power on at once if it is off or a cut is armed (:meth:`restore`).

        The call is answered by :meth:`restore_done`, which asks for a sample taken after it: what
        the core knows of the rotor is the samples it got, and those from before the call may
        belong to a plant that has stopped since (killed: its last levitated samples say nothing
        of a plant started again, whose rotor counts as levitated once its own samples show it)."""
        powered_on = self.state != "energised"
        was_levitated = not powered_on and self.monitor.levitated
        if powered_on:
            self.restore()
        return RestoreRequest(powered_on, was_levitated, self.samples, self.sessions, self.last_t)

    def restore_done(self, request: RestoreRequest) -> bool:
        """Power on, and the rotor levitated in a sample taken after ``request``."""
        return self.state == "energised" and self.monitor.levitated and self.samples > request.samples
