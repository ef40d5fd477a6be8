"""Prescribed-performance bounds (3)-(4), (63), the transformation (6), (9)-(10) and p, l of (19)-(20)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usv_gym.bounds import (
    PAPER_BOUNDS,
    Z_CLIP,
    BoundValues,
    PerformanceBounds,
    barrier_l,
    barrier_p,
    barrier_partials,
    clipped_transformed_error,
    margin,
    normalised_error,
    transform,
    transformed_error,
)

ASYM = PerformanceBounds(
    up0=(2.0, 0.7, 1.5), up_inf=(0.3, 0.2, 0.4), low0=(0.5, 3.0, 1.0), low_inf=(0.1, 0.6, 0.2),
    rate_up=(0.4, 1.1, 0.2), rate_low=(0.9, 0.3, 0.0),
)  # fmt: skip
BOUNDS = pytest.mark.parametrize("bounds", [PAPER_BOUNDS, ASYM], ids=["paper", "asym"])


def _inside(rng, b: BoundValues, frac=0.95):
    """Errors strictly inside -e_low < e < e_up, ``frac`` of the way to the bounds at most."""
    u = rng.uniform(-frac, frac, b.low.shape)
    return np.where(u < 0, u * b.low, u * b.up)


def test_paper_bounds_are_eq_63():
    """PAPER_BOUNDS are (63): ē1 = e̲1 = 0.9e^{-0.5t}+0.1, ē2 = 4.9e^{-0.5t}+0.1, e̲2 = 0.9e^{-0.5t}+0.1,
    ē3 = 2.95e^{-0.5t}+0.05, e̲3 = 2.8e^{-0.5t}+3.2."""
    t = np.array([0.0, 1.0, 7.5, 40.0])
    ex = np.exp(-0.5 * t)[:, None]
    b = PAPER_BOUNDS.evaluate(t)
    np.testing.assert_allclose(b.up, ex * [0.9, 4.9, 2.95] + [0.1, 0.1, 0.05], rtol=1e-14)
    np.testing.assert_allclose(b.low, ex * [0.9, 0.9, 2.8] + [0.1, 0.1, 3.2], rtol=1e-14)


@BOUNDS
def test_bound_derivatives_match_finite_differences(bounds):
    """The closed-form ė and ë of the exponential bounds (4) equal central differences."""
    t = np.linspace(0.0, 15.0, 61)
    h = 1e-5
    b, bp, bm = bounds.evaluate(t), bounds.evaluate(t + h), bounds.evaluate(t - h)
    np.testing.assert_allclose((bp.up - bm.up) / (2 * h), b.dup, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose((bp.low - bm.low) / (2 * h), b.dlow, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose((bp.dup - bm.dup) / (2 * h), b.ddup, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose((bp.dlow - bm.dlow) / (2 * h), b.ddlow, rtol=1e-7, atol=1e-10)
    # They start at up0/low0 and shrink monotonically towards up_inf/low_inf.
    np.testing.assert_allclose(b.up[0], bounds.up0)
    np.testing.assert_allclose(b.low[0], bounds.low0)
    assert np.all(np.diff(b.up, axis=0) <= 0) and np.all(np.diff(b.low, axis=0) <= 0)
    np.testing.assert_allclose(bounds.evaluate(np.array([1e4])).up[0], bounds.up_inf)


@settings(max_examples=200, deadline=None)
@given(
    u=st.floats(-0.999, 0.999),
    low=st.floats(1e-3, 1e3),
    up=st.floats(1e-3, 1e3),
)
def test_transform_inverts_transformed_error(u, low, up):
    """T of (9) inverts z of (10): e = e_up · T(z(e), γ) for every e in the band, with γ = e_low/e_up."""
    e = u * (low if u < 0 else up)
    e_a, low_a, up_a = np.array([e]), np.array([low]), np.array([up])
    z = transformed_error(e_a, low_a, up_a)
    assert np.isfinite(z).all()
    np.testing.assert_allclose(up * transform(z, low_a / up_a), e_a, rtol=1e-9, atol=1e-12 * max(low, up))


@settings(max_examples=200, deadline=None)
@given(z=st.floats(-15, 15), gamma=st.floats(1e-3, 1e3))
def test_transform_range_and_zero(z, gamma):
    """T(z, γ) of (9) meets (6): -γ < T < 1 (up to rounding in the saturated tails), T(0) = 0, sign T = sign z."""
    T = float(transform(np.array([z]), np.array([gamma]))[0])
    assert -gamma * (1 + 1e-12) <= T <= 1 + 1e-12
    if abs(z) < 5:
        assert -gamma < T < 1
    if abs(z) > 1e-12:  # below that e^z - e^-z rounds to 0
        assert np.sign(T) == np.sign(z)


def test_transform_limits_and_monotone():
    """T(·, γ) of (9) increases from -γ (z → -∞) to 1 (z → ∞), with T(0, γ) = 0 (6)."""
    z = np.linspace(-20, 20, 4001)
    for gamma in (0.2, 1.0, 6.0 / 3.0, 64.0):
        T = transform(z, np.full_like(z, gamma))
        assert np.all(np.diff(T) >= -1e-15) and np.all(np.diff(T[1000:3000]) > 0)
        assert T[0] == pytest.approx(-gamma, rel=1e-12) and T[-1] == pytest.approx(1.0, rel=1e-12)
        assert transform(np.zeros(1), np.array([gamma]))[0] == 0.0
    # With γ = 1 it is tanh, the symmetric case after (10).
    np.testing.assert_allclose(transform(z, np.ones_like(z)), np.tanh(z), atol=1e-15)


def test_transformed_error_zero_at_zero_and_diverges_at_bounds():
    """z of (10) vanishes iff e = 0 and tends to ∓∞ at -e_low and e_up (the barrier)."""
    low, up = np.array([0.5]), np.array([2.0])
    assert transformed_error(np.zeros(1), low, up)[0] == pytest.approx(0.0, abs=1e-15)
    assert transformed_error(np.array([2.0 - 1e-12]), low, up)[0] > 10
    assert transformed_error(np.array([-0.5 + 1e-12]), low, up)[0] < -10


@BOUNDS
def test_barrier_p_is_dz_de_and_l_is_dz_dt(bounds):
    """p of (19) equals ∂z/∂e and l of (20) equals ∂z/∂t, by central differences of z(e, t) of (10)."""
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 10.0, 41)
    b = bounds.evaluate(t)
    e = _inside(rng, b, 0.9)
    h = 1e-6
    dz_de = (transformed_error(e + h, b.low, b.up) - transformed_error(e - h, b.low, b.up)) / (2 * h)
    np.testing.assert_allclose(barrier_p(e, b.low, b.up), dz_de, rtol=1e-6)
    bp, bm = bounds.evaluate(t + h), bounds.evaluate(t - h)
    dz_dt = (transformed_error(e, bp.low, bp.up) - transformed_error(e, bm.low, bm.up)) / (2 * h)
    np.testing.assert_allclose(barrier_l(e, b), dz_dt, rtol=1e-5, atol=1e-8)
    assert np.all(barrier_p(e, b.low, b.up) > 0)  # p > 0 (after (19))


@BOUNDS
def test_zdot_equals_p_edot_plus_l_along_a_trajectory(bounds):
    """Along any smooth e(t) inside the band, dz/dt = p ė + l ((19)-(20) with e_low, e_up restored)."""
    t = np.linspace(0.5, 8.0, 31)
    h = 1e-6

    def e_of(tt):  # a smooth error well inside the shrinking band: |e| < up·low/(up+low) < min(up, low)
        b = bounds.evaluate(tt)
        return (0.6 * np.sin(tt) + 0.3 * np.cos(2 * tt))[:, None] * b.up * b.low / (b.up + b.low)

    def z_of(tt):
        b = bounds.evaluate(tt)
        return transformed_error(e_of(tt), b.low, b.up)

    b = bounds.evaluate(t)
    e = e_of(t)
    edot = (e_of(t + h) - e_of(t - h)) / (2 * h)
    zdot = (z_of(t + h) - z_of(t - h)) / (2 * h)
    np.testing.assert_allclose(barrier_p(e, b.low, b.up) * edot + barrier_l(e, b), zdot, rtol=1e-5, atol=1e-8)


@BOUNDS
def test_barrier_partials_match_finite_differences(bounds):
    """barrier_partials' z, p, l equal (10), (19), (20), and p_e, p_t, l_e, l_t equal central differences of p and l."""
    rng = np.random.default_rng(1)
    t = np.linspace(0.0, 10.0, 41)
    b = bounds.evaluate(t)
    e = _inside(rng, b, 0.9)
    bp = barrier_partials(e, b)
    np.testing.assert_allclose(bp.z, transformed_error(e, b.low, b.up), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(bp.p, barrier_p(e, b.low, b.up), rtol=1e-12)
    np.testing.assert_allclose(bp.l, barrier_l(e, b), rtol=1e-12, atol=1e-14)
    h = 1e-6
    plus, minus = barrier_partials(e + h, b), barrier_partials(e - h, b)
    np.testing.assert_allclose(bp.p_e, (plus.p - minus.p) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(bp.l_e, (plus.l - minus.l) / (2 * h), rtol=1e-5, atol=1e-7)
    later, earlier = barrier_partials(e, bounds.evaluate(t + h)), barrier_partials(e, bounds.evaluate(t - h))
    np.testing.assert_allclose(bp.p_t, (later.p - earlier.p) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(bp.l_t, (later.l - earlier.l) / (2 * h), rtol=1e-5, atol=1e-7)
    # Mixed partials of z commute: ∂p/∂t = ∂²z/∂e∂t = ∂l/∂e.
    np.testing.assert_allclose(bp.p_t, bp.l_e, rtol=1e-12)


@BOUNDS
def test_total_derivatives_of_p_and_l(bounds):
    """Along e(t), ṗ = p_e ė + p_t and l̇ = l_e ė + l_t (what the controllers use for α̇)."""
    t = np.linspace(0.5, 8.0, 31)
    h = 1e-6

    def e_of(tt):
        b = bounds.evaluate(tt)
        return 0.9 * np.sin(1.3 * tt)[:, None] * b.up * b.low / (b.up + b.low)

    def pl(tt):
        q = barrier_partials(e_of(tt), bounds.evaluate(tt))
        return q.p, q.l

    q = barrier_partials(e_of(t), bounds.evaluate(t))
    edot = (e_of(t + h) - e_of(t - h)) / (2 * h)
    (pp, lp), (pm, lm) = pl(t + h), pl(t - h)
    np.testing.assert_allclose(q.p_e * edot + q.p_t, (pp - pm) / (2 * h), rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(q.l_e * edot + q.l_t, (lp - lm) / (2 * h), rtol=1e-5, atol=1e-7)


def test_margin_values():
    """margin is 1 mid-band, 0 on either bound, negative outside, and linear in between."""
    low, up = np.array([1.0, 0.5, 3.0]), np.array([2.0, 0.5, 0.2])
    mid = 0.5 * (up - low)
    np.testing.assert_allclose(margin(mid, low, up), 1.0)
    np.testing.assert_allclose(margin(up, low, up), 0.0, atol=1e-15)
    np.testing.assert_allclose(margin(-low, low, up), 0.0, atol=1e-15)
    assert np.all(margin(up + 0.1, low, up) < 0) and np.all(margin(-low - 0.1, low, up) < 0)
    assert np.all(margin(np.zeros(3), low, up) > 0)


def test_normalised_error_values():
    """normalised_error is e/e_up above zero and e/e_low below: 0 at e = 0 and ±1 on the bounds."""
    low, up = np.array([1.0, 0.5, 3.0]), np.array([2.0, 0.5, 0.2])
    np.testing.assert_allclose(normalised_error(up, low, up), 1.0)
    np.testing.assert_allclose(normalised_error(-low, low, up), -1.0)
    np.testing.assert_array_equal(normalised_error(np.zeros(3), low, up), 0.0)


@settings(max_examples=300, deadline=None)
@given(e=st.floats(allow_nan=True, allow_infinity=True), low=st.floats(1e-3, 1e3), up=st.floats(1e-3, 1e3))
def test_clipped_transformed_error_finite_everywhere(e, low, up):
    """clipped z is finite for every e (incl. ±inf, NaN), equals z of (10) inside, and ±Z_CLIP at/beyond the bounds."""
    e_a, low_a, up_a = np.array([e]), np.array([low]), np.array([up])
    zc = float(clipped_transformed_error(e_a, low_a, up_a)[0])
    assert np.isfinite(zc) and -Z_CLIP <= zc <= Z_CLIP
    if np.isfinite(e) and -low < e < up:
        assert zc == pytest.approx(float(np.clip(transformed_error(e_a, low_a, up_a)[0], -Z_CLIP, Z_CLIP)))
    elif np.isfinite(e) or np.isinf(e):
        assert zc == (Z_CLIP if e >= up else -Z_CLIP)


def test_check_encloses():
    """check_encloses accepts -e_low(0) < e0 < e_up(0) (Assumption 2) and rejects the boundary and outside."""
    PAPER_BOUNDS.check_encloses(np.array([0.0, 3.0, -2.0]))  # the paper's initial error
    for e0, axis in (((1.0, 0, 0), "e_1"), ((0, -1.0, 0), "e_2"), ((0, 0, 3.0), "e_3"), ((0, 0, -6.5), "e_3")):
        with pytest.raises(ValueError, match=axis):
            PAPER_BOUNDS.check_encloses(np.array(e0))


def test_scaled_bounds():
    """scaled(f) multiplies every magnitude by f and keeps the rates, so the transformed error is scale-invariant."""
    b2 = ASYM.scaled(2.0)
    assert b2.up0 == tuple(2 * x for x in ASYM.up0) and b2.low_inf == tuple(2 * x for x in ASYM.low_inf)
    assert b2.rate_up == ASYM.rate_up and b2.rate_low == ASYM.rate_low
    t = np.array([0.0, 3.0])
    b, bb = ASYM.evaluate(t), b2.evaluate(t)
    e = 0.3 * b.up
    np.testing.assert_allclose(transformed_error(2 * e, bb.low, bb.up), transformed_error(e, b.low, b.up), rtol=1e-12)
    with pytest.raises(ValueError, match="factor"):
        ASYM.scaled(0.0)
