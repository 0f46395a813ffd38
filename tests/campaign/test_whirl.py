"""Whirl classification (amb_plant/whirl.py) on constructed orbits with a known answer, and on a
real drop whose answer follows from the physics."""
import math

import numpy as np
import pytest

from amb_plant import load_parameters
from amb_plant.streamed_drop import Duration, run_streamed_drop
from amb_plant.whirl import (BACKWARD, BOUNCING, FORWARD, FREE, ROLLING, WhirlClassifier, classify_orbit,
                             summarise_windows)

RATE = 100e3            # the plant's output grid
SPIN = 2 * math.pi * 200.0
CLEARANCE = 125e-6


def _orbit(duration, whirl_ratio=0.0, contact=None, t0=0.0, wobble_deg=0.0, spin=SPIN):
    """Journal centre on the clearance circle whose angle advances at whirl_ratio * spin (plus an
    optional wobble), contact force 10 N where ``contact(t)`` is true (always by default)."""
    t = t0 + np.arange(int(round(duration * RATE))) / RATE
    phi = -math.pi / 4 + whirl_ratio * spin * (t - t0) + math.radians(wobble_deg) * np.sin(2 * math.pi * 37 * t)
    x, y = CLEARANCE * np.cos(phi), CLEARANCE * np.sin(phi)
    fn = np.where(contact(t), 10.0, 0.0) if contact is not None else np.full(t.size, 10.0)
    return t, x, y, fn, spin * t


@pytest.mark.parametrize("ratio,kind", [(1.0, FORWARD), (0.5, FORWARD), (-1.0, BACKWARD), (-40.0, BACKWARD)])
def test_sustained_contact_going_round_is_a_whirl_with_the_sign_of_the_orbit(ratio, kind):
    """Orbit angular velocity = ratio x spin in contact all the time: every window has that whirl
    ratio and the drop is that whirl (the ratio -40 is a dry-friction backward whirl, 8 kHz)."""
    out = classify_orbit(*_orbit(0.1, ratio))
    assert out["class"] == kind
    assert {w.kind for w in out["windows"]} == {kind}
    np.testing.assert_allclose([w.whirl_ratio for w in out["windows"]], ratio, rtol=1e-6)
    # the windows tile the record: time in the class = its length (one sample interval short)
    assert out["time_s"][kind] == pytest.approx(0.1, abs=2 / RATE)


def test_contact_without_going_round_is_rolling_contact():
    """The journal stays at the bottom (+-20 deg wobble) in permanent contact: over a window of
    two revolutions (4 pi) the orbit angle moves at most 40 deg, so |lambda| <= 0.056."""
    out = classify_orbit(*_orbit(0.1, 0.0, wobble_deg=20.0))
    assert out["class"] == ROLLING
    assert all(abs(w.whirl_ratio) <= math.radians(40) / (4 * math.pi) + 1e-9 for w in out["windows"])


def test_intermittent_contact_is_bouncing_and_no_contact_is_free():
    """Contact 30 % of the time (impacts every 2 ms) is bouncing, whatever the orbit does; a
    journal that never touches is free."""
    def impacts(t):
        return np.mod(t, 2e-3) < 0.6e-3
    assert classify_orbit(*_orbit(0.1, -1.0, contact=impacts))["class"] == BOUNCING
    assert classify_orbit(*_orbit(0.1, 1.0, contact=lambda t: t < 0))["class"] == FREE


def _hops(share, period=1e-3):
    """Contact ``share`` of the time: the journal leaves the race for (1 - share) x ``period`` once
    per period (brief separations of a whirl that hops)."""
    return lambda t: np.mod(t, period) < share * period


@pytest.mark.parametrize("ratio,share,kind", [(-47.0, 0.85, BACKWARD), (-47.0, 0.6, BACKWARD), (1.0, 0.85, FORWARD),
                                              (0.0, 0.85, BOUNCING), (-47.0, 0.3, BOUNCING)])
def test_a_whirl_with_brief_separations_is_classified_by_its_whirl_ratio(ratio, share, kind):
    """The issue's case: a dry-friction backward whirl (lambda = -47 = -R_r/c_r) in contact 85 % of the
    time (a 0.15 ms hop every 1 ms, 10 hops per revolution) is a backward whirl, window by window and
    for the drop, and its whole record counts as time in backward whirl (what the campaign's rows
    and whirl map carry). The constructed orbit's contact share and whirl ratio are the known
    answer: each window's measured values match them. Contact without going round at 85 % stays
    bouncing (not sustained enough for rolling contact), and mostly-flying impacts (30 %) are
    bouncing whatever lambda is."""
    out = classify_orbit(*_orbit(0.1, ratio, contact=_hops(share)))
    windows = out["windows"][:-1]           # the last, partial window is cut anywhere in a hop cycle
    np.testing.assert_allclose([w.contact_fraction for w in windows], share, atol=0.01)
    np.testing.assert_allclose([w.whirl_ratio for w in windows], ratio, rtol=1e-6, atol=1e-9)
    assert {w.kind for w in windows} == {kind}
    assert out["class"] == kind
    if kind in (BACKWARD, FORWARD):
        assert out["time_s"][kind] == pytest.approx(0.1, abs=2 / RATE)


def test_a_short_backward_whirl_after_bouncing_classifies_the_drop():
    """0.2 s of bouncing, then 0.05 s of backward whirl (20 % of the time after first contact,
    above the 10 % rule): the drop is a backward whirl and its time in backward whirl is
    0.05 s to within one window (2 revolutions = 10 ms)."""
    bounce = _orbit(0.2, 0.0, contact=lambda t: np.mod(t, 2e-3) < 0.6e-3)
    whirl = _orbit(0.05, -5.0, t0=0.2)
    parts = [np.concatenate([a, b]) for a, b in zip(bounce, whirl)]
    parts[4] = SPIN * parts[0]
    out = classify_orbit(*parts)
    assert out["class"] == BACKWARD
    assert out["time_s"][BACKWARD] == pytest.approx(0.05, abs=0.01)
    assert out["time_s"][BOUNCING] == pytest.approx(0.2, abs=0.01)


def test_streaming_in_chunks_gives_the_same_windows_as_one_pass():
    """The classifier is fed per recorder flush in a drop: chunk boundaries must not matter."""
    t, x, y, fn, th = _orbit(0.08, -2.0, contact=lambda t: np.mod(t, 7e-3) < 6.5e-3)
    whole = WhirlClassifier()
    whole.feed(t, x, y, fn, th)
    whole.finish()
    chunked = WhirlClassifier()
    rng = np.random.default_rng(3)
    cuts = np.sort(rng.choice(np.arange(1, t.size), 60, replace=False))
    for a, b in zip(np.concatenate([[0], cuts]), np.concatenate([cuts, [t.size]])):
        chunked.feed(t[a:b], x[a:b], y[a:b], fn[a:b], th[a:b])
    chunked.finish()
    assert [w.kind for w in chunked.windows] == [w.kind for w in whole.windows]
    np.testing.assert_allclose([w.whirl_ratio for w in chunked.windows], [w.whirl_ratio for w in whole.windows],
                               rtol=1e-9)
    np.testing.assert_allclose([w.t1 for w in chunked.windows], [w.t1 for w in whole.windows], rtol=0, atol=1e-12)
    assert summarise_windows(chunked.windows) == summarise_windows(whole.windows)


def test_real_drop_with_a_large_unbalance_and_no_friction_whirls_forward_synchronously():
    """A real drop (0.1 s after the cut) with e_r = 50 um and mu = 0: the unbalance force
    m_r e_r w^2 = 169 N is eight times the weight, so it holds the journal on the race and drags
    it round with the rotor angle, and without friction nothing drives a backward orbit — the
    journal must whirl forward at the spin speed (lambda = 1). The landing (first 30 ms, bounces)
    may be anything; after it every window is a forward whirl. Per window of two revolutions the
    orbit leads or lags the rotor angle by some degrees (measured lambda 0.91-1.13), but a
    synchronous whirl cannot drift: over all those windows together lambda is 1 within 3 %.
    """
    params = load_parameters(overrides={"rotor.unbalance_eccentricity_mm": 0.05, "contact.mu_dynamic": 0.0,
                                        "contact.mu_static": 0.0})
    drop = run_streamed_drop(params, "sdcb", seed=1, duration=Duration(after_drop_s=0.1))
    assert drop.metrics["whirl_class_left"] == FORWARD
    assert drop.metrics["backward_whirl_s_left"] == 0.0
    late = [w for w in drop.windows["left"] if w.t0 >= 0.03 - 1e-9]
    assert late and all(w.kind == FORWARD for w in late)
    np.testing.assert_allclose([w.whirl_ratio for w in late], 1.0, rtol=0.15)
    assert np.mean([w.whirl_ratio for w in late]) == pytest.approx(1.0, rel=0.03)   # windows of equal angle
    assert drop.metrics["forward_whirl_s_left"] >= 0.06
