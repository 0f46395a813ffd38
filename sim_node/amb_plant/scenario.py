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

from .model import layout as L
from .model.plant import Plant, Recorder
from .sensors import EddyCurrentProbes
from .truth import truth_rows


class EmbeddedController:
    """Probe -> PID -> amplifier -> relay, sample by sample, in the plant's process."""

    def __init__(self, params, sample_rate=None, immediate_cut=False, delay_samples=0, seed=0):
        self.gains = PidGains.from_params(params, sample_rate)
        self.sample_time = self.gains.sample_time
        self.pid = DiscretePid(self.gains)
        self.relay = PowerRelay((params.gravity.gx, params.gravity.gy), immediate=immediate_cut)
        self.probes = EddyCurrentProbes.from_params(params, self.sample_time, np.random.default_rng(seed))
        self.delay_samples = int(delay_samples)
        self._pending: list[np.ndarray] = []
        self.pid.reset(static_control_current(params))

    #: run stretches of samples in the compiled loop where it applies (see :meth:`can_compile`)
    compiled = True

    def can_compile(self, plant: Plant) -> bool:
        """The compiled loop (integrate/levitated.py) covers the energised relay (which has nothing
        to observe), ideal probes and no transport delay, on an explicit pair."""
        p = self.probes
        return (self.compiled and plant.compiled_loop_supported and self.relay.state == "energised"
                and p.noise_rms == 0.0 and p.alpha == 1.0 and self.delay_samples == 0)

    def run_compiled(self, plant: Plant, k0: int, n_samples: int) -> None:
        """Samples k0 .. k0 + n - 1 in the compiled loop; the PID object keeps the state."""
        state = pid_compiled.pack(self.pid)
        plant.run_embedded_samples(k0, n_samples, self.sample_time, pid_compiled.coefficients(self.pid), state,
                                   self.probes.sensitivity, self.probes.offset, plant.params.rotor.sensor_offset,
                                   self.relay.zeta)
        pid_compiled.unpack(self.pid, state)

    def step(self, plant: Plant) -> None:
        """Read the probes at plant.t, compute the command and hold it for one sample."""
        disp = plant.sensor_displacements()
        volts = self.probes.sample(disp)
        current = self.pid.update(volts)
        self.relay.observe(plant.t, disp)
        if self.delay_samples:
            self._pending.append(current)
            current = self._pending.pop(0) if len(self._pending) > self.delay_samples else np.zeros(4)
        plant.set_input(current, self.relay.zeta)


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
        controller.run_compiled(plant, k0, n)
        return
    for k in range(k0, k0 + n):
        controller.step(plant)
        plant.advance((k + 1) * ts, recorder)


def prepare_levitated(params, catcher="ddcb", seed=0, rtol=None, method=None, sample_rate=None,
                      immediate_cut=False):
    """A plant spinning at the paper's speed, centred, with a controller holding its weight."""
    plant = Plant(params, catcher, seed=seed, rtol=rtol, method=method)
    plant.set_spin_speed(params.rotor.spin_speed)
    rng = np.random.default_rng(None if seed is None else seed + 1_000_003)
    # the drop phase is left open by the paper: start the rotor at a random angle
    plant.y[L.SPIN_ANGLE] = rng.uniform(0.0, 2 * math.pi)
    controller = EmbeddedController(params, sample_rate=sample_rate, immediate_cut=immediate_cut, seed=seed)
    return plant, controller


def run_drop(params, catcher="ddcb", seed=0, after_drop=0.5, rtol=None, method=None, pre_trigger=0.005,
             output_rate=None, progress=None, sample_rate=None) -> DropResult:
    """Levitate, cut at the lowest orbit point, integrate ``after_drop`` seconds of the drop.

    ``progress(fraction, text)`` is called as the drop advances. The output grid (default
    ``params.simulation.output_rate``) starts ``pre_trigger`` seconds before the cut.
    """
    plant, ctrl = prepare_levitated(params, catcher, seed, rtol, method, sample_rate)
    ts = ctrl.sample_time
    rate = output_rate or params.simulation.output_rate
    w0 = time.perf_counter()
    settle = params.simulation.levitation
    levitate(plant, ctrl, max(settle - pre_trigger, 0.0))
    recorder = Recorder(1.0 / rate, plant.t)
    levitate(plant, ctrl, pre_trigger, recorder)
    ctrl.relay.request_cut()
    # wait for the lowest point (at most one revolution plus a sample)
    limit = plant.t + 2 * math.pi / max(params.rotor.spin_speed, 1.0) + 2 * ts
    while ctrl.relay.state != "cut":
        if plant.t > limit:
            raise RuntimeError("the orbit's lowest point was not found within one revolution")
        ctrl.step(plant)
        if ctrl.relay.state == "cut":
            break
        plant.advance(plant.t + ts, recorder)
    t_cut = plant.t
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
