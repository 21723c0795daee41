"""Tests for proact.control.admittance: the paper's filter, deadband and mass-damper update."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from proact.control.admittance import (
    Admittance,
    AdmittanceLayer,
    AdmittanceParams,
    WrenchFilter,
    deadband,
    lowpass_alpha,
)

PARAMS = AdmittanceParams()
M = np.array(PARAMS.M_diag)
D = np.array(PARAMS.D_diag)
DT = PARAMS.dt
NO_DEADBAND = AdmittanceParams(deadband_force=0.0, deadband_torque=0.0)


def test_defaults_are_the_papers():
    assert PARAMS.M_diag == (2.0, 2.0, 2.0, 0.05, 0.05, 0.05)
    assert PARAMS.D_diag == (25.0, 25.0, 25.0, 6.0, 6.0, 6.0)
    assert (PARAMS.dt, PARAMS.cutoff_hz) == (0.002, 0.8)
    assert (PARAMS.deadband_force, PARAMS.deadband_torque) == (5.0, 1.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        PARAMS.dt = 0.001  # type: ignore[misc]


# --------------------------------------------------------------------------- mass-damper


def test_step_response_matches_discrete_closed_form_and_continuous_solution():
    w = np.array([30.0, -20.0, 10.0, 2.0, -3.0, 1.5])  # constant filtered wrench, N and N·m
    adm = Admittance()
    n = 1500  # 3 s: >> the slowest time constant M/D = 0.08 s
    v = np.array([adm.step(w) for _ in range(n)])
    k = np.arange(1, n + 1)[:, None]
    h = D * DT / M  # λΔt per component, λ = D/M
    a = 1.0 - h
    # The recursion v_k = a v_{k-1} + (Δt/M) w has the closed form v_k = (w/D)(1 − a^k).
    np.testing.assert_allclose(v, (w / D) * (1.0 - a**k), rtol=1e-12, atol=1e-15)
    # Continuous solution v(t) = (w/D)(1 − e^{−λt}). With b = e^{−h} and b − a = e^{−h} − 1 + h,
    # h²/2 − h³/6 <= b − a <= h²/2, and k(b − a)a^{k−1} <= b^k − a^k <= k(b − a)b^{k−1}:
    # the Euler error lies between these two bounds, so the check is tight in both directions.
    err = v - (w / D) * (1.0 - np.exp(-(D / M) * k * DT))
    upper = np.abs(w / D) * k * h**2 / 2 * np.exp(-h * (k - 1))
    lower = np.abs(w / D) * k * (h**2 / 2 - h**3 / 6) * a ** (k - 1)
    rounding = 1e-13 * np.abs(w / D)  # float64 rounding accumulated by the recursion
    assert np.all(np.abs(err) <= upper * (1 + 1e-9) + rounding)
    resolved = (
        lower > 1e3 * rounding
    )  # where the error is well above rounding (it decays like k·a^k)
    assert resolved[:50].all()
    assert np.all(np.abs(err)[resolved] >= lower[resolved] * (1 - 1e-9))
    assert np.all((np.sign(err) == np.sign(w))[resolved])  # a < e^{−h}: Euler approaches w/D faster
    # Largest error, max over k of k h²/2 e^{−h(k−1)} ≈ h/(2e): 0.46 % of w/D (force), 4.4 %
    # (torque)
    np.testing.assert_allclose(np.abs(err).max(axis=0) / np.abs(w / D), h / (2 * np.e), rtol=0.15)
    # Steady state w/D: 1.2 m/s per 30 N; 0.25 rad/s per 1.5 N·m.
    np.testing.assert_allclose(v[-1], w / D, rtol=1e-9)


def test_decay_without_input():
    adm = Admittance()
    for _ in range(200):
        adm.step([40.0, -30.0, 20.0, 3.0, -2.0, 1.5])
    v0 = adm.v_adm
    assert np.all(np.abs(v0) > 0.2)
    a = 1.0 - D * DT / M  # decay factor per tick: 0.9875 (force), 0.76 (torque)
    v = np.array([adm.step(np.zeros(6)) for _ in range(1000)])
    np.testing.assert_allclose(v[0], a * v0, rtol=1e-14)
    np.testing.assert_allclose(v[1:] / v[:-1], np.broadcast_to(a, (999, 6)), rtol=1e-12)
    np.testing.assert_allclose(v, a ** np.arange(1, 1001)[:, None] * v0, rtol=1e-11)
    # the continuous rate: log(a)/Δt = −D/M to first order in DΔt/M
    np.testing.assert_allclose(np.log(a) / DT, -D / M, rtol=(D * DT / M).max())
    assert np.all(np.abs(v[-1]) < 1e-9)  # 2 s later: e^{-25} of the force-channel velocity


# --------------------------------------------------------------------------- deadband and filter


def test_deadband_hard_by_default_and_shrinkage_on_request():
    x = np.array([4.9, -4.9, 5.0, 7.0, -7.0, 5.0 + 1e-9])
    np.testing.assert_array_equal(deadband(x, 5.0), [0.0, 0.0, 0.0, 7.0, -7.0, 5.0 + 1e-9])
    np.testing.assert_allclose(
        deadband(x, 5.0, "shrink"), [0.0, 0.0, 0.0, 2.0, -2.0, 1e-9], atol=1e-15
    )
    np.testing.assert_allclose(
        deadband([0.9, -0.9, 1.5, -1.5], 1.0, "shrink"), [0.0, 0.0, 0.5, -0.5]
    )
    for mode in ("hard", "shrink"):
        np.testing.assert_array_equal(deadband([3.0, -2.0], 0.0, mode), [3.0, -2.0])
    with pytest.raises(ValueError, match="mode"):
        deadband(x, 5.0, "soft")
    with pytest.raises(ValueError, match="deadband_mode"):
        AdmittanceParams(deadband_mode="soft")
    assert AdmittanceParams().deadband_mode == "hard"


@pytest.mark.parametrize("mode", ["hard", "shrink"])
def test_layer_fast_path_matches_filter_and_admittance_in_both_modes(mode):
    params = AdmittanceParams(deadband_mode=mode)
    layer, filt, adm = AdmittanceLayer(params), WrenchFilter(params), Admittance(params)
    rng = np.random.default_rng(3)
    nominal = np.zeros(6)
    for k in range(2000):
        raw = 12.0 * np.sin(0.01 * k + np.arange(6)) + rng.normal(0.0, 1.0, 6)
        out = layer.update(raw, nominal)
        expected = adm.step(filt.update(raw))
        assert np.array_equal(out, expected)
    # 12 N amplitude: in hard mode the force channel passes values above 5 N unchanged
    assert np.any(layer.v_adm != 0.0)


def test_filter_deadband_zeroes_small_wrenches_and_admittance_stays_at_rest():
    layer = AdmittanceLayer()
    raw = np.array([4.9, -4.9, 4.9, 0.9, -0.9, 0.9])
    nominal = np.array([0.3, 0.0, 0.0, 0.0, 0.0, 0.1])
    for _ in range(5000):  # 10 s: the low-pass state converges to the raw wrench
        assert np.array_equal(layer.update(raw, nominal), nominal)
    np.testing.assert_allclose(layer.filter.lowpassed, raw, rtol=1e-9)
    np.testing.assert_array_equal(layer.v_adm, np.zeros(6))


def test_filter_applies_lowpass_then_deadband():
    filt = WrenchFilter()
    raw = np.array([10.0, -12.0, 5.0, 1.5, -3.0, 0.5])
    out = np.array([filt.update(raw) for _ in range(5000)])
    # 5 N force and 0.5 N·m torque stay inside their (5 N, 1 N·m) bands: zeroed
    np.testing.assert_allclose(out[-1], [10.0, -12.0, 0.0, 1.5, -3.0, 0.0], atol=1e-8)
    # first sample: lowpass α·raw, all inside the deadband
    np.testing.assert_array_equal(out[0], np.zeros(6))
    # the filtered force rises like 1 − (1 − α)^k and passes once it exceeds 5 N
    k = np.arange(1, 5001)
    lowpassed = 10.0 * (1.0 - (1.0 - filt.alpha) ** k)
    np.testing.assert_allclose(out[:, 0], np.where(lowpassed > 5.0, lowpassed, 0.0), atol=1e-11)
    shrink = WrenchFilter(AdmittanceParams(deadband_mode="shrink"))
    out = np.array([shrink.update(raw) for _ in range(5000)])
    np.testing.assert_allclose(out[-1], [5.0, -7.0, 0.0, 0.5, -2.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(out[:, 0], np.maximum(lowpassed - 5.0, 0.0), atol=1e-11)
    filt.reset()
    np.testing.assert_array_equal(filt.lowpassed, np.zeros(6))


def test_lowpass_alpha_is_zoh_exact():
    alpha = lowpass_alpha(0.8, 0.002)
    assert alpha == pytest.approx(1.0 - math.exp(-2 * math.pi * 0.8 * 0.002), rel=1e-15)
    assert alpha == pytest.approx(0.0100027, abs=1e-7)


def _steady_state_gain(freq_hz: float) -> float:
    """Amplitude ratio of the filter's response to a unit sinusoid (all six channels)."""
    filt = WrenchFilter(NO_DEADBAND)
    t = np.arange(int(6.0 / DT)) * DT  # 6 s: the transient (τ = 0.2 s) is e^{-15} at 3 s
    phases = np.linspace(0.0, 2.5, 6)
    y = np.array([filt.update(np.sin(2 * np.pi * freq_hz * tk + phases)) for tk in t])
    keep = t >= 3.0
    gains = []
    for ch in range(6):  # least-squares fit of a sin + b cos (+ offset) over the steady part
        arg = 2 * np.pi * freq_hz * t[keep] + phases[ch]
        A = np.c_[np.sin(arg), np.cos(arg), np.ones(keep.sum())]
        coef, *_ = np.linalg.lstsq(A, y[keep, ch], rcond=None)
        gains.append(math.hypot(coef[0], coef[1]))
    assert np.ptp(gains) < 1e-6
    return float(np.mean(gains))


@pytest.mark.parametrize("freq_hz", [0.08, 0.8, 8.0])
def test_lowpass_frequency_response(freq_hz):
    gain = _steady_state_gain(freq_hz)
    alpha = lowpass_alpha(0.8, DT)
    z = np.exp(1j * 2 * np.pi * freq_hz * DT)
    discrete = abs(alpha / (1.0 - (1.0 - alpha) / z))  # H(z) of y_k = y_{k-1} + α(x_k − y_{k-1})
    continuous = 1.0 / math.sqrt(1.0 + (freq_hz / 0.8) ** 2)
    assert gain == pytest.approx(discrete, abs=1e-5)
    assert 20 * math.log10(gain) == pytest.approx(20 * math.log10(continuous), abs=0.1)
    if freq_hz == 0.8:
        assert -3.15 < 20 * math.log10(gain) < -2.9  # −3 dB at the cutoff


# --------------------------------------------------------------------------- the layer


def test_layer_equals_independent_recursion_and_target_is_nominal_plus_v_adm():
    rng = np.random.default_rng(7)
    layer = AdmittanceLayer()
    alpha = 1.0 - math.exp(-2 * math.pi * 0.8 * 0.002)
    width = np.array([5.0, 5.0, 5.0, 1.0, 1.0, 1.0])
    y = np.zeros(6)
    v = np.zeros(6)
    for _ in range(2000):
        raw = rng.normal(0.0, 4.0, 6) + np.array([20.0, -15.0, 0.0, 2.0, 0.0, -1.5])
        nominal = rng.normal(0.0, 0.2, 6)
        target = layer.update(raw, nominal)
        y = y + alpha * (raw - y)
        w_tilde = np.where(np.abs(y) > width, y, 0.0)  # the hard deadband
        v = np.linalg.solve(np.diag(M), w_tilde - D * v) * DT + v
        np.testing.assert_allclose(layer.v_adm, v, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(target, nominal + layer.v_adm)
        np.testing.assert_array_equal(Admittance.target_twist(nominal, layer.v_adm), target)
    assert np.abs(v[[0, 1, 3, 5]]).min() > 0.05  # the pushes moved the admittance
    layer.reset()
    np.testing.assert_array_equal(layer.v_adm, np.zeros(6))
    np.testing.assert_array_equal(layer.filter.lowpassed, np.zeros(6))


def test_compliance_only_target_is_the_admittance_velocity():
    layer = AdmittanceLayer()
    for _ in range(500):
        target = layer.update([30.0, 0.0, 0.0, 0.0, 0.0, 2.0], np.zeros(6))
    np.testing.assert_array_equal(target, layer.v_adm)
    assert target[0] > 0.1 and target[5] > 0.01 and np.all(target[1:5] == 0.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_raises_and_leaves_state_unchanged(bad):
    layer = AdmittanceLayer()
    for _ in range(300):
        layer.update([30.0, -10.0, 0.0, 2.0, 0.0, 0.0], np.zeros(6))
    v_before, lp_before = layer.v_adm, layer.filter.lowpassed
    wrench = np.array([30.0, -10.0, 0.0, 2.0, 0.0, 0.0])
    wrench[1] = bad
    with pytest.raises(ValueError, match="wrench_ee_raw"):
        layer.update(wrench, np.zeros(6))
    nominal = np.zeros(6)
    nominal[4] = bad
    with pytest.raises(ValueError, match="twist_ee_nominal"):
        layer.update(np.zeros(6), nominal)
    with pytest.raises(ValueError, match="wrench_ee_filtered"):
        layer.admittance.step(wrench)
    with pytest.raises(ValueError, match="wrench_ee"):
        layer.filter.update(wrench)
    np.testing.assert_array_equal(layer.v_adm, v_before)
    np.testing.assert_array_equal(layer.filter.lowpassed, lp_before)
    # and the layer carries on exactly like a twin that never saw the bad samples
    twin = AdmittanceLayer()
    for _ in range(300):
        twin.update([30.0, -10.0, 0.0, 2.0, 0.0, 0.0], np.zeros(6))
    for _ in range(3):
        np.testing.assert_array_equal(
            layer.update([1.0, 8.0, 0, 0, 0, 0], np.zeros(6)),
            twin.update([1.0, 8.0, 0, 0, 0, 0], np.zeros(6)),
        )


def test_overflow_raises_and_leaves_state_unchanged():
    tiny = AdmittanceParams(
        M_diag=(1e-300,) * 6, D_diag=(1e-300,) * 6, deadband_force=0.0, deadband_torque=0.0
    )
    layer = AdmittanceLayer(tiny)
    with pytest.raises(ValueError, match="overflow"):
        layer.update(np.full(6, 1e12), np.zeros(6))
    np.testing.assert_array_equal(layer.v_adm, np.zeros(6))
    np.testing.assert_array_equal(layer.filter.lowpassed, np.zeros(6))


def test_wrong_shapes_raise():
    layer = AdmittanceLayer()
    with pytest.raises(ValueError, match="shape"):
        layer.update(np.zeros(3), np.zeros(6))
    with pytest.raises(ValueError, match="shape"):
        layer.update(np.zeros(6), np.zeros((1, 6)))
    with pytest.raises(ValueError, match="v_adm"):
        Admittance.target_twist(np.zeros(6), np.zeros(5))


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"M_diag": (2.0, 2.0, -2.0, 0.05, 0.05, 0.05)}, "M_diag"),
        ({"M_diag": (2.0, 2.0, 2.0, 0.05, 0.05)}, "M_diag"),
        ({"D_diag": (25.0, 25.0, 25.0, 6.0, 6.0, float("nan"))}, "D_diag"),
        ({"D_diag": (0.0, 25.0, 25.0, 6.0, 6.0, 6.0)}, "D_diag"),
        ({"dt": 0.0}, "dt"),
        ({"dt": float("inf")}, "dt"),
        ({"cutoff_hz": -0.8}, "cutoff_hz"),
        ({"cutoff_hz": 300.0}, "Nyquist"),
        ({"deadband_force": -1.0}, "deadband_force"),
        ({"deadband_torque": float("nan")}, "deadband_torque"),
        ({"M_diag": (0.01,) * 6}, "unstable"),
    ],
)
def test_invalid_params_rejected(changes, field):
    with pytest.raises(ValueError, match=field):
        AdmittanceParams(**changes)


# --------------------------------------------------------------------------- the 500 Hz fast path


def test_layer_update_equals_filter_then_admittance_bit_for_bit():
    """The layer's plain-float update is the same arithmetic as WrenchFilter.update +
    Admittance.step."""
    rng = np.random.default_rng(21)
    layer, filt, adm = AdmittanceLayer(), WrenchFilter(), Admittance()
    for k in range(3000):
        raw = rng.normal(0.0, 8.0, 6) * rng.choice([0.0, 0.3, 1.0, 5.0])  # rests and pushes
        if k % 7 == 0:
            raw[rng.integers(6)] = -raw[rng.integers(6)]
        nominal = rng.normal(0.0, 0.3, 6)
        target = layer.update(raw, nominal)
        expected = nominal + adm.step(filt.update(raw))
        np.testing.assert_array_equal(target, expected)
        np.testing.assert_array_equal(layer.filter.lowpassed, filt.lowpassed)
        np.testing.assert_array_equal(layer.v_adm, adm.v_adm)
        # the deadband keeps the sign of a zero the way numpy does (sign(y) * 0)
        assert np.array_equal(np.signbit(layer.v_adm), np.signbit(adm.v_adm))


def test_layer_overflow_in_either_stage_raises_and_leaves_both_states_unchanged():
    # admittance stage: a finite filtered wrench whose step overflows (M⁻¹ w > 1.8e308)
    tiny_mass = AdmittanceParams(
        M_diag=(1e-300,) * 6, D_diag=(1e-300,) * 6, deadband_force=0.0, deadband_torque=0.0
    )
    layer = AdmittanceLayer(tiny_mass)
    layer.update(np.full(6, 1e-3), np.zeros(6))
    v_before, lp_before = layer.v_adm, layer.filter.lowpassed
    assert np.all(v_before > 0.0)
    with pytest.raises(ValueError, match="admittance state overflows"):
        layer.update(np.full(6, 1e12), np.zeros(6))
    np.testing.assert_array_equal(layer.v_adm, v_before)
    np.testing.assert_array_equal(layer.filter.lowpassed, lp_before)
    # filter stage: a huge state and a huge sample of the other sign, x - y overflows
    layer = AdmittanceLayer()
    layer.filter._lowpassed = np.full(6, 1.7e308)
    with pytest.raises(ValueError, match="filter state overflows"):
        layer.update(np.full(6, -1.7e308), np.zeros(6))
    np.testing.assert_array_equal(layer.filter.lowpassed, np.full(6, 1.7e308))
    np.testing.assert_array_equal(layer.v_adm, np.zeros(6))
