"""Excitation signals, their one-line refusals, the amplitude rule, and the force injection point."""
from __future__ import annotations

import math

import numpy as np
import pytest

from amb_plant import Plant
from amb_plant.excitation import ExcitationError, Injection, check_amplitude, parse_request
from amb_plant.model import layout as L

TS = 1e-5


def test_multisine_lines_skip_the_running_speed_harmonics_and_are_flat():
    ex = parse_request({"signal": "multisine", "channel": "x1", "amplitude": 0.08, "f_min_hz": 10, "f_max_hz": 1000,
                        "resolution_hz": 10, "avoid_hz": 200, "periods": 3}, TS)
    assert ex.period == 10000 and ex.length == 30000
    assert list(ex.lines_hz[:3]) == [10.0, 20.0, 30.0] and 200.0 not in ex.lines_hz and 190.0 in ex.lines_hz
    assert len(ex.lines_hz) == 100 - 5                          # 10..1000 without 200, 400, ..., 1000
    seq = ex.samples(ex.period)
    assert np.max(np.abs(seq)) == pytest.approx(0.08)           # amplitude = the signal's peak
    spec = np.abs(np.fft.rfft(seq))
    lines = spec[ex.line_bins]
    np.testing.assert_allclose(lines, lines[0], rtol=1e-9)      # equal lines
    others = np.delete(spec, ex.line_bins)
    assert np.max(others) < 1e-9 * lines[0]                     # nothing anywhere else (no leakage)
    assert np.all(ex.samples(40000)[30000:] == 0.0)             # ends after its periods


def test_a_resolution_that_does_not_divide_the_speed_leaves_both_neighbours_out():
    ex = parse_request({"signal": "multisine", "channel": "y2", "amplitude": 0.01, "f_min_hz": 150,
                        "f_max_hz": 260, "resolution_hz": 31.25, "avoid_hz": 200}, TS)
    assert list(ex.lines_hz) == [156.25, 250.0]            # 187.5 and 218.75 lie either side of 200 Hz


def test_sine_stepped_sine_and_chirp():
    sine = parse_request({"signal": "sine", "channel": "x2", "amplitude": 2.0, "frequency_hz": 1000,
                          "point": "force"}, TS)
    assert sine.unit == "N" and sine.length is None
    assert sine.value(25) == pytest.approx(2.0)                 # a quarter period of 1 kHz
    steps = parse_request({"signal": "stepped_sine", "channel": "x1", "amplitude": 0.1,
                           "frequencies_hz": [100, 1000], "periods": 3, "settle_periods": 1}, TS)
    assert [(s[1], s[2]) for s in steps.steps] == [(1000, 3000), (100, 300)]
    chirp = parse_request({"signal": "chirp", "channel": "x1", "amplitude": 0.1, "f_min_hz": 10, "f_max_hz": 1000,
                           "duration_s": 0.1, "sweep": "linear"}, TS)
    assert chirp.length == 10000 and np.max(np.abs(chirp.sequence)) <= 0.1 + 1e-12
    inj = Injection()
    inj.start(steps, k0=7)
    assert inj.at(7) == ([0.0] * 4, [0.0] * 4)                  # sin(0) on x1
    assert inj.at(7 + 250)[0][0] == pytest.approx(0.1)          # a quarter period of 100 Hz
    assert inj.at(7 + 4399) is not None and inj.at(7 + 4400) is None and not inj.active   # 4000 + 400 samples


@pytest.mark.parametrize("request_,entry,why", [
    ({"signal": "noise", "channel": "x1", "amplitude": 1}, "signal", "sine | stepped_sine | multisine | chirp"),
    ({"signal": "sine", "channel": "z1", "amplitude": 1, "frequency_hz": 10}, "channel", "x1 | y1 | x2 | y2"),
    ({"signal": "sine", "channel": "x1", "amplitude": -1, "frequency_hz": 10}, "amplitude", "accepted (0, 5] V"),
    ({"signal": "sine", "channel": "x1", "amplitude": 1, "frequency_hz": 60000}, "frequency_hz", "below Nyquist"),
    ({"signal": "sine", "channel": "x1", "amplitude": 1, "frequency_hz": 10, "phase": 1}, "phase", "unknown entry"),
    ({"signal": "multisine", "channel": "x1", "amplitude": 1, "f_min_hz": 500, "f_max_hz": 100,
      "resolution_hz": 10}, "f_max_hz", "must exceed f_min_hz"),
    ({"signal": "multisine", "channel": "x1", "amplitude": 1, "f_min_hz": 200, "f_max_hz": 200,
      "resolution_hz": 200, "avoid_hz": 200}, "f_max_hz", "must exceed"),
    ({"signal": "chirp", "channel": "x1", "amplitude": 1, "f_min_hz": 10, "f_max_hz": 100, "duration_s": 0.1,
      "sweep": "cubic"}, "sweep", "linear | log"),
    ({"signal": "sine", "channel": "x1", "point": "current", "amplitude": 1, "frequency_hz": 10}, "point",
     "probe"),
])
def test_bad_requests_are_refused_with_one_line(request_, entry, why):
    with pytest.raises(ExcitationError) as exc:
        parse_request(request_, TS)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(f"excitation: entry '{entry}'"), msg
    assert why in msg, msg


def test_amplitude_rule(params):
    """Predicted excursion = orbit + 6 E / G_probe (G_probe = 20 V/mm): the zone-A target is
    (0.3 x 125 um - orbit) x 20000 / 6; a request that could reach 125 um is refused."""
    orbit = 12e-6
    target = (0.3 * 125e-6 - orbit) * 20000.0 / 6
    amp, note = check_amplitude("probe", None, params, orbit)
    assert amp == pytest.approx(target)
    assert check_amplitude("probe", 0.05, params, orbit) == (0.05, "")
    amp, note = check_amplitude("probe", 0.2, params, orbit)
    assert amp == pytest.approx(target) and note.startswith("excitation amplitude reduced from 0.2")
    with pytest.raises(ExcitationError, match=r"entry 'amplitude' = 0.5 V is not accepted: .* onto the catcher "
                                              r"bearings \(125 um\)"):
        check_amplitude("probe", 0.5, params, orbit)
    # a force: 6 F / k_x (k_x = 2.66e5 N/m): 6 N would be 135 um
    with pytest.raises(ExcitationError, match="amplitude' = 6 N"):
        check_amplitude("force", 6.0, params, 0.0)


def test_a_force_at_an_amb_plane_accelerates_and_tilts_the_rotor_as_newton_says(params):
    """Magnets off, no gravity, rotor not spinning: F at plane 1 (z = -l_a) for 1 ms gives
    x = F t^2 / (2 m) and theta_y = (z F) t^2 / (2 J) (eq. 6 moments); the injection is the plant's
    input U_FORCE, independent of the amplifier switches."""
    p = params.with_overrides({"gravity.gx_m_s2": 0.0, "gravity.gy_m_s2": 0.0})
    plant = Plant(p, "ddcb", seed=0)
    plant.set_input(np.zeros(4), np.zeros(4))
    f = 2.0
    plant.set_disturbance_force([f, 0.0, 0.0, 0.0])
    assert plant.u[L.U_FORCE] == f
    t = 1e-3
    plant.advance(t)
    m, jt, la = p.rotor.mass, p.rotor.transverse_moi, p.rotor.amb_offset
    assert plant.y[L.X] == pytest.approx(f * t * t / (2 * m), rel=1e-6)
    assert plant.y[L.TILT_Y] == pytest.approx(-la * f * t * t / (2 * jt), rel=1e-6)
    assert plant.y[L.Y] == pytest.approx(0.0, abs=1e-15)
    assert math.isfinite(plant.outputs()[L.AUX_AMB_FORCE]) and plant.outputs()[L.AUX_AMB_FORCE] == 0.0
