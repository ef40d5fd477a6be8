"""Reference trajectories η_d(t) with closed-form η̇_d, η̈_d (Assumption 2), and the §5 line-ellipse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usv_gym.references import (
    REFERENCES,
    Circle,
    FigureEight,
    FixedPoint,
    PaperLineEllipse,
    StraightLine,
    UserReference,
)

REFS = {
    "paper": PaperLineEllipse(),
    "paper-lab": PaperLineEllipse(t_c=10.0, speed=0.3, a=3.0, b=2.0, omega=0.1),
    "line": StraightLine(origin=(1.0, -2.0), speed=0.7, heading=2.3),
    "circle+": Circle(origin=(1.0, 2.0), radius=4.0, omega=0.15),
    "circle-": Circle(origin=(-1.0, 0.5), radius=6.0, omega=-0.2),
    "figure-eight": FigureEight(origin=(2.0, 1.0), a=8.0, omega=0.07),
    "fixed-point": FixedPoint(1.0, -3.0, 0.4),
}


def _times(name: str) -> np.ndarray:
    t = np.linspace(0.0, 120.0, 241)
    if name.startswith("paper"):
        t = t[np.abs(t - 10.0) > 0.05]  # away from t_c, where the reference is not C^2
    return t[t > 0.05]


@pytest.mark.parametrize("name", list(REFS))
def test_derivatives_match_finite_differences(name):
    """The closed-form η̇_d and η̈_d of every reference equal central differences of η_d and η̇_d (Assumption 2)."""
    ref = REFS[name]
    t = _times(name)
    h = 1e-5
    v, vp, vm = ref.evaluate(t), ref.evaluate(t + h), ref.evaluate(t - h)
    np.testing.assert_allclose((vp.eta - vm.eta) / (2 * h), v.deta, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose((vp.deta - vm.deta) / (2 * h), v.ddeta, rtol=1e-6, atol=1e-7)
    for a in v:
        assert a.shape == (t.size, 3) and np.all(np.isfinite(a))


@pytest.mark.parametrize("name", list(REFS))
def test_batched_evaluation_matches_scalar(name):
    """Evaluation is batched: row i of evaluate(t) equals evaluate([t_i])."""
    ref = REFS[name]
    t = np.array([0.0, 3.3, 10.0, 10.5, 77.0])
    batch = ref.evaluate(t)
    for i, ti in enumerate(t):
        one = ref.evaluate(np.array([ti]))
        for a, b in zip(batch, one, strict=True):
            np.testing.assert_allclose(a[i], b[0], rtol=1e-14, atol=1e-14)


def test_paper_reference_values():
    """PaperLineEllipse is §5's x_d = 3t, y_d = ψ_d = 0 (t ≤ t_c), then 3t_c + 30 sin(0.1s), 20 - 20 cos(0.1s), 0.1s."""
    ref = PaperLineEllipse()
    t = np.array([0.0, 4.0, 10.0, 25.0, 60.0])
    s = np.maximum(t - 10.0, 0.0)
    expected = np.where(
        (t <= 10.0)[:, None],
        np.stack([3 * t, 0 * t, 0 * t], 1),
        np.stack([30 + 30 * np.sin(0.1 * s), 20 - 20 * np.cos(0.1 * s), 0.1 * s], 1),
    )
    np.testing.assert_allclose(ref.evaluate(t).eta, expected, rtol=1e-14, atol=1e-13)


@pytest.mark.parametrize("ref", [REFS["paper"], REFS["paper-lab"]], ids=["paper", "lab"])
def test_paper_reference_continuity_at_tc(ref):
    """At t_c position and velocity are continuous while ψ̇_d jumps by ω and ÿ_d by bω²."""
    eps = 1e-9
    before, after = ref.evaluate(np.array([ref.t_c - eps])), ref.evaluate(np.array([ref.t_c + eps]))
    np.testing.assert_allclose(after.eta, before.eta, atol=1e-7)
    np.testing.assert_allclose(after.deta[:, :2], before.deta[:, :2], atol=1e-7)
    assert after.deta[0, 2] - before.deta[0, 2] == pytest.approx(ref.omega, abs=1e-9)
    assert after.ddeta[0, 1] - before.ddeta[0, 1] == pytest.approx(ref.b * ref.omega**2, abs=1e-9)
    # With the paper's numbers: ψ̇_d jumps 0 -> 0.1 and ÿ_d 0 -> 0.2.
    if ref.speed == 3.0:
        assert after.deta[0, 2] == pytest.approx(0.1) and after.ddeta[0, 1] == pytest.approx(0.2)


@pytest.mark.parametrize("name", ["line", "circle+", "circle-", "figure-eight"])
def test_heading_is_path_tangent(name):
    """Line, circle (both ω signs) and figure-eight set ψ_d to the path tangent: body-frame reference sway is 0.

    (The §5 ellipse is deliberately not of this kind: ψ_d = ω s while the tangent of an a ≠ b ellipse is not.)
    """
    ref = REFS[name]
    t = _times(name)
    v = ref.evaluate(t)
    psi = v.eta[:, 2]
    tangent = np.arctan2(v.deta[:, 1], v.deta[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (psi - tangent))), 0.0, atol=1e-9)
    v_d = -np.sin(psi) * v.deta[:, 0] + np.cos(psi) * v.deta[:, 1]
    np.testing.assert_allclose(v_d, 0.0, atol=1e-9)


@pytest.mark.parametrize("omega", [0.15, -0.15])
def test_circle_geometry_both_directions(omega):
    """Circle starts at the origin heading +x, stays R from its centre (0, ±R): left turn for ω > 0, right for ω < 0."""
    R = 4.0
    ref = Circle(origin=(0.0, 0.0), radius=R, omega=omega)
    t = np.linspace(0.0, 2 * math.pi / abs(omega), 200)
    v = ref.evaluate(t)
    np.testing.assert_allclose(v.eta[0], [0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(v.deta[0, :2], [R * abs(omega), 0.0], atol=1e-15)
    centre = np.array([0.0, math.copysign(R, omega)])
    np.testing.assert_allclose(np.linalg.norm(v.eta[:, :2] - centre, axis=1), R, rtol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(v.deta[:, :2], axis=1), R * abs(omega), rtol=1e-12)
    assert np.sign(v.eta[1:-1, 1]).tolist() == [math.copysign(1, omega)] * (t.size - 2)
    np.testing.assert_allclose(v.deta[:, 2], omega)


def test_figure_eight_heading_continuous_over_two_periods():
    """FigureEight's ψ_d is continuous (never wrapped) over two periods and stays in [-5π/4, π/4]."""
    ref = FigureEight(a=6.0, omega=0.05)
    period = 2 * math.pi / ref.omega
    t = np.linspace(0.0, 2 * period, 20001)
    v = ref.evaluate(t)
    psi, dpsi = v.eta[:, 2], v.deta[:, 2]
    dt = t[1] - t[0]
    steps = np.abs(np.diff(psi))
    assert steps.max() <= 1.01 * np.abs(dpsi).max() * dt + 1e-12
    assert psi.min() >= -1.25 * math.pi - 1e-9 and psi.max() <= 0.25 * math.pi + 1e-9
    assert psi.min() < -1.2 * math.pi and psi.max() > 0.24 * math.pi  # the whole sweep is covered
    # The heading is periodic, and the integral of ψ̇_d reproduces it (no hidden 2π jumps).
    np.testing.assert_allclose(psi[-1], psi[0], atol=1e-9)
    integral = psi[0] + np.concatenate([[0.0], np.cumsum(0.5 * (dpsi[1:] + dpsi[:-1]) * dt)])
    np.testing.assert_allclose(psi, integral, atol=1e-5)


def test_figure_eight_is_a_lemniscate_of_gerono():
    """FigureEight traces x = a sin(ωt), y = (a/2) sin(2ωt) about its origin: a²y² = x²(a² - x²)."""
    ref = FigureEight(origin=(2.0, 1.0), a=8.0, omega=0.07)
    t = np.linspace(0, 100, 101)
    x, y = ref.evaluate(t).eta[:, 0] - 2.0, ref.evaluate(t).eta[:, 1] - 1.0
    # Gerono: y = x cos(ωt) with cos² = 1 - x²/a², so a² y² = x² (a² - x²).
    np.testing.assert_allclose(64.0 * y**2, x**2 * (64.0 - x**2), atol=1e-9)


def test_fixed_point_is_constant():
    """FixedPoint holds (x, y, ψ) with zero first and second derivatives."""
    v = FixedPoint(1.0, -3.0, 0.4).evaluate(np.linspace(0, 50, 11))
    np.testing.assert_array_equal(v.eta, np.tile([1.0, -3.0, 0.4], (11, 1)))
    np.testing.assert_array_equal(v.deta, 0.0)
    np.testing.assert_array_equal(v.ddeta, 0.0)


def test_straight_line_values():
    """StraightLine moves at speed V along heading θ from its origin: η_d = (o + V t (cos θ, sin θ), θ)."""
    v = REFS["line"].evaluate(np.array([0.0, 10.0]))
    np.testing.assert_allclose(v.eta[1], [1.0 + 7.0 * math.cos(2.3), -2.0 + 7.0 * math.sin(2.3), 2.3])
    np.testing.assert_array_equal(v.ddeta, 0.0)


def test_registry():
    """Every built-in reference is registered under its name."""
    assert set(REFERENCES) == {"paper", "line", "circle", "figure-eight", "fixed-point"}
    for name, cls in REFERENCES.items():
        assert cls.name == name


# -- UserReference -----------------------------------------------------------------------------------


def _user_circle(t):
    return (np.stack([np.cos(t), np.sin(t), t], 1), np.stack([-np.sin(t), np.cos(t), 1 + 0 * t], 1),
            np.stack([-np.cos(t), -np.sin(t), 0 * t], 1))  # fmt: skip


def test_user_reference_passes_through():
    """A valid user function is returned unchanged (as float arrays)."""
    t = np.array([0.0, 1.0, 2.0])
    v = UserReference(_user_circle).evaluate(t)
    for a, b in zip(v, _user_circle(t), strict=True):
        np.testing.assert_array_equal(a, b)


def _wrong_shape(t):
    return np.zeros((t.size, 2)), np.zeros((t.size, 3)), np.zeros((t.size, 3))


def _transposed(t):
    return np.zeros((3, t.size)), np.zeros((t.size, 3)), np.zeros((t.size, 3))


def _nan(t):
    return np.zeros((t.size, 3)), np.full((t.size, 3), np.nan), np.zeros((t.size, 3))


def _inf(t):
    return np.zeros((t.size, 3)), np.zeros((t.size, 3)), np.full((t.size, 3), np.inf)


def _two(t):
    return np.zeros((t.size, 3)), np.zeros((t.size, 3))


def _list(t):
    return [np.zeros((t.size, 3))] * 3


@pytest.mark.parametrize(
    ("fn", "match"),
    [
        (_wrong_shape, "eta_d must have shape"),
        (_transposed, "eta_d must have shape"),
        (_nan, "deta_d is not finite"),
        (_inf, "ddeta_d is not finite"),
        (_two, "must return"),
        (_list, "must return"),
        (None, "callable"),
        (42, "callable"),
    ],
)
def test_user_reference_rejects_bad_output(fn, match):
    """UserReference rejects wrong shapes, non-finite values and non-callables with a ValueError at construction."""
    with pytest.raises(ValueError, match=match):
        UserReference(fn)


def test_user_reference_checks_every_evaluation():
    """A user reference that goes non-finite later is caught at that evaluation, not silently passed on."""

    ref = UserReference(_late_nan)
    ref.evaluate(np.array([1.0]))
    with pytest.raises(ValueError, match="eta_d is not finite"):
        ref.evaluate(np.array([1.0, 6.0]))


def _late_nan(t):
    eta = np.where((t > 5.0)[:, None], np.nan, np.zeros((t.size, 3)))
    return eta, np.zeros((t.size, 3)), np.zeros((t.size, 3))
