"""The paper's experiment in-process: levitate at 200 Hz, cut the AMB power at the lowest orbit
point, drop onto the catcher bearings (section 4). The controller is ``amb_control``'s discrete
PID and relay, the same objects controller_node runs (embedded placement).

    result = run_drop(load_parameters(), catcher="ddcb", seed=1, after_drop=0.5)
    result.t, result.truth      # time histories on the output grid (truth.TRUTH_COLUMNS)
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from amb_control import DiscretePid, PidGains, PowerRelay, pid_compiled, static_control_current
from amb_control.relay import LOCK_PATIENCE_REVOLUTIONS
from amb_control.lti import LtiController, check_sample_time

from .elements.amb import CoilAmplifier, MagneticBearing

from .model import layout as L
from .model.plant import Plant, Recorder
from .sensors import EddyCurrentProbes
from .truth import truth_rows


class EmbeddedController:
    """Probe -> control law -> amplifier -> relay, sample by sample, in the plant's process.

    The law is the paper's PID, or with ``design`` a controller from a file (``amb_control.lti``);
    the coils follow the command through :class:`~amb_plant.elements.amb.CoilAmplifier` (at once
    unless ``amb.amplifier_voltage_limit_V`` is set). :meth:`step` takes the excitation's
    injections (volts added to the probe signals, forces at the AMB planes).
    """

    def __init__(self, params, sample_rate=None, immediate_cut=False, delay_samples=0, seed=0, design=None):
        self.gains = PidGains.from_params(params, sample_rate)
        self.sample_time = self.gains.sample_time
        self.design = design
        if design is None:
            self.law = DiscretePid(self.gains)
        else:
            check_sample_time(design, self.sample_time)     # a law made for another rate is refused here too
            self.law = LtiController(design, self.gains.setpoint, self.gains.current_limit)
        self.relay = PowerRelay.from_params(params, self.gains, immediate_cut)
        self.probes = EddyCurrentProbes.from_params(params, self.sample_time, np.random.default_rng(seed))
        self.amplifier = CoilAmplifier(MagneticBearing.from_params(params), self.sample_time)
        self.delay_samples = int(delay_samples)
        self._pending: list[np.ndarray] = []
        self.static_current = static_control_current(params)
        self.law.reset(self.static_current)
        self.amplifier.reset(self.static_current)

    #: run stretches of samples in the compiled loop where it applies (see :meth:`can_compile`)
    compiled = True

    def can_compile(self, plant: Plant) -> bool:
        """The compiled loop (integrate/levitated.py) covers the paper's PID with the energised relay,
        ideal probes, an ideal current amplifier and no transport delay, on an explicit pair. (The
        relay's synchronous fit is fed again by :func:`levitate` for the last revolutions before
        a cut can be requested.)"""
        p = self.probes
        return (self.compiled and plant.compiled_loop_supported and self.relay.state == "energised"
                and self.design is None and not self.amplifier.active
                and p.noise_rms == 0.0 and p.alpha == 1.0 and self.delay_samples == 0)

    def relay_warmup_samples(self) -> int:
        """Samples the relay's synchronous fit needs before a cut (two revolutions: phase and the
        running-speed estimate), plus one."""
        fit = self.relay.fit
        return 0 if fit is None else 2 * fit.n + 1

    def run_compiled(self, plant: Plant, k0: int, n_samples: int) -> None:
        """Samples k0 .. k0 + n - 1 in the compiled loop; the PID object keeps the state."""
        state = pid_compiled.pack(self.pid)
        plant.run_embedded_samples(k0, n_samples, self.sample_time, pid_compiled.coefficients(self.pid), state,
                                   self.probes.sensitivity, self.probes.offset, plant.params.rotor.sensor_offset,
                                   self.relay.zeta)
        pid_compiled.unpack(self.pid, state)

    @property
    def pid(self):
        """The control law (named for the days when it was always the PID)."""
        return self.law

    def step(self, plant: Plant, probe_injection=None, force_injection=None):
        """Read the probes at plant.t, compute the command and hold it for one sample.

        ``probe_injection`` (V, 4 axes) is added to the probe volts before the law sees them,
        ``force_injection`` (N, 4 axes) held at the AMB planes; returns the volts the law saw.
        Law and relay see the same probe signal as in the other placements: the volts (with the
        `probe:` noise and bandwidth, and any injection), the relay the displacements computed from
        them (eq. 1 inverted, as ``ControllerCore.displacement``).
        """
        disp = plant.sensor_displacements()
        volts = self.probes.sample(disp)
        if probe_injection is not None:
            volts = volts + probe_injection
        if force_injection is not None:
            plant.set_disturbance_force(force_injection)
        current = self.law.update(volts)
        self.relay.observe(plant.t, self.probes.displacement(volts))
        if self.delay_samples:
            self._pending.append(current)
            current = self._pending.pop(0) if len(self._pending) > self.delay_samples else np.zeros(4)
        if self.amplifier.active:
            current = self.amplifier.drive(current, plant.amb_displacements(), self.relay.zeta)
        plant.set_input(current, self.relay.zeta)
        return volts


@dataclass
class DropResult:
    """Outcome of :func:`run_drop`; times are sim times, ``t_cut`` the power-cut instant."""

    catcher: str
    seed: int
    t_cut: float
    t: np.ndarray
    truth: np.ndarray            # rows of truth.TRUTH_COLUMNS on the output grid
    events: list
    wall_s: float                # integration after the cut (compile excluded)
    rhs_evals: int
    steps_accepted: int
    steps_rejected: int
    levitation_wall_s: float
    t_end: float = 0.0
    params: object = field(repr=False, default=None)


def levitate(plant: Plant, controller: EmbeddedController, duration: float, recorder=None) -> None:
    """Run the closed loop for ``duration`` seconds, one controller sample per advance (compiled
    where :meth:`EmbeddedController.can_compile` allows: the same arithmetic, see integrate/levitated.py)."""
    ts = controller.sample_time
    n = int(round(duration / ts))
    k0 = int(round(plant.t / ts))
    if recorder is None and isinstance(controller, EmbeddedController) and controller.can_compile(plant):
        # the compiled loop does not feed the relay: its last revolutions run in Python so that the
        # synchronous fit holds the same samples as in a loop run wholly sample by sample
        n_compiled = max(n - controller.relay_warmup_samples(), 0)
        controller.run_compiled(plant, k0, n_compiled)
        k0 += n_compiled
        n -= n_compiled
    for k in range(k0, k0 + n):
        controller.step(plant)
        plant.advance((k + 1) * ts, recorder)


def prepare_levitated(params, catcher="ddcb", seed=0, rtol=None, method=None, sample_rate=None,
                      immediate_cut=False, design=None):
    """A plant spinning at the paper's speed, centred, with a controller holding its weight
    (the paper's PID, or the controller file ``design``)."""
    plant = Plant(params, catcher, seed=seed, rtol=rtol, method=method)
    plant.set_spin_speed(params.rotor.spin_speed)
    rng = np.random.default_rng(None if seed is None else seed + 1_000_003)
    # the drop phase is left open by the paper: start the rotor at a random angle
    plant.y[L.SPIN_ANGLE] = rng.uniform(0.0, 2 * math.pi)
    controller = EmbeddedController(params, sample_rate=sample_rate, immediate_cut=immediate_cut, seed=seed,
                                    design=design)
    return plant, controller


def cut_at_lowest_point(plant: Plant, controller: EmbeddedController, recorder=None) -> float:
    """Request the power cut and run the loop sample by sample until the relay opens; returns the
    cut time (s). The relay cuts one revolution plus a sample after a locked fit; a fit that
    re-tunes to the running speed refills one revolution, one without lock gives up after
    LOCK_PATIENCE_REVOLUTIONS (then cuts)."""
    ts = controller.sample_time
    controller.relay.request_cut()
    revolutions = 2 + LOCK_PATIENCE_REVOLUTIONS
    limit = plant.t + revolutions * 2 * math.pi / max(plant.params.rotor.spin_speed, 1.0) + 2 * ts
    while controller.relay.state != "cut":
        if plant.t > limit:
            raise RuntimeError(f"the orbit's lowest point was not found within {revolutions} revolutions")
        controller.step(plant)
        if controller.relay.state == "cut":
            break
        plant.advance(plant.t + ts, recorder)
    return plant.t


def run_drop(params, catcher="ddcb", seed=0, after_drop=0.5, rtol=None, method=None, pre_trigger=0.005,
             output_rate=None, progress=None, sample_rate=None) -> DropResult:
    """Levitate, cut at the lowest orbit point, integrate ``after_drop`` seconds of the drop.

    ``progress(fraction, text)`` is called as the drop advances. The output grid (default
    ``params.simulation.output_rate``) starts ``pre_trigger`` seconds before the cut.
    """
    plant, ctrl = prepare_levitated(params, catcher, seed, rtol, method, sample_rate)
    rate = output_rate or params.simulation.output_rate
    w0 = time.perf_counter()
    settle = params.simulation.levitation
    levitate(plant, ctrl, max(settle - pre_trigger, 0.0))
    recorder = Recorder(1.0 / rate, plant.t)
    levitate(plant, ctrl, pre_trigger, recorder)
    t_cut = cut_at_lowest_point(plant, ctrl, recorder)
    levitation_wall = time.perf_counter() - w0
    stats0 = plant.stats.copy()
    w1 = time.perf_counter()
    chunk = 0.01
    t_end = t_cut + after_drop
    while plant.t < t_end - 1e-12:
        plant.advance(min(plant.t + chunk, t_end), recorder)
        if progress is not None:
            progress((plant.t - t_cut) / after_drop, f"t = {plant.t - t_cut:.3f} s after the cut")
    wall = time.perf_counter() - w1
    d = plant.stats - stats0
    t, y, aux = recorder.arrays()
    modes = np.concatenate(recorder.mode_chunks) if recorder.mode_chunks else np.zeros((0, 2))
    truth = truth_rows(params, t, y, aux, modes)
    return DropResult(catcher, seed, t_cut, t, truth, list(plant.events), wall, int(d[0]), int(d[1]),
                      int(d[2]), levitation_wall, plant.t, params)
