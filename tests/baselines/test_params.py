"""Parameter dataclasses: §5's numbers as defaults, the ANNC network layout of §5 (docs/paper-notes.md), and
validation that names the offending field."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines import ANNC, MBC, ANNCParams, MBCParams
from baselines.policy import NO_ENV
from baselines.rbf import grid_centres, rbf_features

NAN, INF = math.nan, math.inf


def test_mbc_defaults_are_section_5():
    """MBC defaults = §5: k_11 = 0.1, k_12 = 0.4, k_13 = 0.8, K_2 = diag[2, 5], k_31 = 10, k_d1 = 2,
    K_d2 = diag[2, 2], ε_1 = 6, ε_2 = 4, ξ_1(0) = 0, ξ_2(0) = [9, 2], β(0) = 0 (§5's β̇(0) = 0 read as β(0))."""
    p = MBCParams()
    assert p.k1 == (0.1, 0.4, 0.8)
    assert p.k2 == (2.0, 5.0)
    assert p.k31 == 10.0
    assert p.kd1 == 2.0
    assert p.kd2 == (2.0, 2.0)
    assert (p.eps1, p.eps2) == (6.0, 4.0)
    assert (p.beta0, p.xi1_0, p.xi2_0) == (0.0, 0.0, (9.0, 2.0))
    ctrl = MBC(NO_ENV)
    assert ctrl.params == p
    np.testing.assert_array_equal(ctrl.initial_state(2), [[0.0, 0.0, 9.0, 2.0]] * 2)


def test_annc_defaults_are_section_5():
    """ANNC defaults = §5: k_11 = 0.1, k_12 = 0.1, k_13 = 0.4, k_41 = 2, K_5 = diag[3, 3], Γ = (2, 10, 4),
    σ = (0.2, 0.2, 0.4), k_d3 = 4, K_d4 = diag[3, 1], k_wu = 2, K_wvr = diag[6, 10], ε = (6, 4), widths
    0.4 and 0.6, ξ_3(0) = −2, ξ_4(0) = [6, 9] (the reading of §5's "ξ_1(0) = −2"), Ŵ_i(0) = 0."""
    p = ANNCParams()
    assert p.k1 == (0.1, 0.1, 0.4)
    assert p.k41 == 2.0
    assert p.k5 == (3.0, 3.0)
    assert p.gamma == (2.0, 10.0, 4.0)
    assert p.sigma == (0.2, 0.2, 0.4)
    assert p.kd3 == 4.0
    assert p.kd4 == (3.0, 1.0)
    assert p.kwu == 2.0
    assert p.kwvr == (6.0, 10.0)
    assert (p.eps1, p.eps2) == (6.0, 4.0)
    assert (p.u_width, p.vr_width, p.width_factor) == (0.4, 0.6, 1.0)
    assert (p.beta0, p.xi3_0, p.xi4_0) == (0.0, -2.0, (6.0, 9.0))
    x0 = ANNC(NO_ENV).initial_state(1)[0]
    assert x0.shape == (4 + 9 + 60 + 60,)
    np.testing.assert_array_equal(x0[:4], [0.0, -2.0, 6.0, 9.0])
    np.testing.assert_array_equal(x0[4:], 0.0)


def test_annc_network_layout_is_section_5():
    """S_1: 9 centres evenly spaced on [−2.4, 0] with both endpoints; S_2 = S_3: 60 centres on the 6 × 10
    grid of [0, 1.5] × [−3, 4] (the default reading), endpoints included: 9 + 60 + 60 weights."""
    ctrl = ANNC(NO_ENV)
    assert ctrl.n_state == 133
    np.testing.assert_allclose(ctrl.c1[:, 0], np.linspace(-2.4, 0.0, 9), atol=1e-15)
    assert ctrl.c1.shape == (9, 1)
    assert ctrl.c2.shape == (60, 2)
    v, r = np.unique(ctrl.c2[:, 0]), np.unique(ctrl.c2[:, 1])
    np.testing.assert_allclose(v, np.linspace(0.0, 1.5, 6), atol=1e-15)
    np.testing.assert_allclose(r, np.linspace(-3.0, 4.0, 10), atol=1e-15)
    grid = {(round(a, 12), round(b, 12)) for a in v for b in r}
    assert {(round(a, 12), round(b, 12)) for a, b in ctrl.c2} == grid


def test_grid_centres_and_rbf_features_are_48():
    """s_j(Z) = exp(−‖Z − c_j‖² / (factor · w²)) of (48): 1 at a centre, e⁻¹ (factor 1) or e^−½
    (factor 2) one width away; grid_centres returns the full product grid."""
    c = grid_centres([(0.0, 1.0), (-1.0, 1.0)], [2, 3])
    assert c.shape == (6, 2)
    s = rbf_features(np.array([[0.0, -1.0], [0.6, -1.0]]), c, 0.6)
    assert s[0, 0] == 1.0
    assert s[1, 0] == pytest.approx(math.exp(-1.0))
    s2 = rbf_features(np.array([[0.6, -1.0]]), c, 0.6, factor=2.0)
    assert s2[0, 0] == pytest.approx(math.exp(-0.5))


MBC_BAD = [
    ("k31", 0.0), ("k31", -1.0), ("kd1", NAN), ("eps1", INF), ("eps1", 0.0), ("eps2", -4.0),
    ("k1", (0.1, 0.4)), ("k1", (0.1, -0.4, 0.8)), ("k1", (0.1, NAN, 0.8)), ("k2", (2.0, 5.0, 1.0)),
    ("k2", (0.0, 5.0)), ("kd2", (2.0, NAN)), ("kd2", (2.0,)), ("xi2_0", (9.0,)), ("xi2_0", (9.0, INF)),
    ("beta0", NAN), ("xi1_0", INF), ("edge", 0.0), ("edge", 0.5), ("edge", NAN), ("k31", "10"),
]  # fmt: skip

ANNC_BAD = [
    ("width_factor", 3.0), ("width_factor", 0.0), ("k41", 0.0), ("kd3", -1.0), ("kwu", NAN), ("eps1", 0.0),
    ("k1", (0.1, 0.1)), ("k5", (3.0, 0.0)), ("gamma", (2.0, 10.0)), ("gamma", (2.0, -10.0, 4.0)),
    ("sigma", (0.2, 0.0, 0.4)), ("sigma", (0.2, 0.2, NAN)), ("kd4", (3.0, -1.0)), ("kwvr", (6.0, 10.0, 1.0)),
    ("xi4_0", (6.0, NAN)), ("xi4_0", (6.0,)), ("xi3_0", INF), ("beta0", NAN),
    ("u_range", (0.0, -2.4)), ("v_range", (1.0, 1.0)), ("r_range", (-3.0,)), ("u_nodes", 1), ("v_nodes", 2.5),
    ("r_nodes", True), ("u_width", 0.0), ("vr_width", -0.6), ("edge", 0.7),
]  # fmt: skip


@pytest.mark.parametrize("field,value", MBC_BAD, ids=[f"{f}={v!r}" for f, v in MBC_BAD])
def test_mbc_params_reject_bad_values_naming_the_field(field, value):
    """MBCParams raises ValueError whose message names the field: non-positive gains, NaN/inf, wrong
    tuple length, edge outside (0, 0.5), non-numbers."""
    with pytest.raises(ValueError, match=rf"MBCParams\.{field}\b"):
        MBCParams(**{field: value})


@pytest.mark.parametrize("field,value", ANNC_BAD, ids=[f"{f}={v!r}" for f, v in ANNC_BAD])
def test_annc_params_reject_bad_values_naming_the_field(field, value):
    """ANNCParams raises ValueError naming the field: width_factor not 1 or 2, non-positive gains, NaN,
    wrong lengths, decreasing ranges, node counts that are not ints ≥ 2, edge outside (0, 0.5)."""
    with pytest.raises(ValueError, match=rf"ANNCParams\.{field}\b"):
        ANNCParams(**{field: value})


def test_valid_alternatives_are_accepted():
    """The documented alternatives construct: width_factor = 2 (the other RBF width convention),
    other grids, numpy inputs (stored as float tuples)."""
    p = ANNCParams(width_factor=2.0, v_nodes=3, r_nodes=4, gamma=np.array([1.0, 2.0, 3.0]))
    assert p.gamma == (1.0, 2.0, 3.0) and isinstance(p.gamma[0], float)
    ctrl = ANNC(NO_ENV, p)
    assert ctrl.n_state == 4 + 9 + 2 * 12
    assert MBCParams(k1=np.array([1, 2, 3])).k1 == (1.0, 2.0, 3.0)


@pytest.mark.parametrize("cls,other", [(MBC, ANNCParams()), (ANNC, MBCParams())])
def test_controllers_reject_foreign_params_and_bad_substeps(cls, other):
    """A controller refuses the other controller's params and substeps that are not ints ≥ 1."""
    with pytest.raises(ValueError, match="params"):
        cls(NO_ENV, other)
    for bad in (0, -1, 2.0, True):
        with pytest.raises(ValueError, match="substeps"):
            cls(NO_ENV, substeps=bad)
