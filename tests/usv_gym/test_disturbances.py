"""Disturbance models τ_w(t) of eq. (1): the §5 load, Gauss-Markov current, waves, constants."""

from __future__ import annotations

import numpy as np
import pytest

from usv_gym.disturbances import (
    DISTURBANCES,
    ConstantDisturbance,
    DisturbanceState,
    GaussMarkovDisturbance,
    NoDisturbance,
    PaperDisturbance,
    WaveDisturbance,
    fill_state,
)
from usv_gym.params import PAPER_TABLE1, SKJETNE_2004

H = 0.02  # control period (s)


def _state(dist, seed=0, n=1, vessel=PAPER_TABLE1, period=H):
    st = DisturbanceState.zeros(n)
    rngs = [np.random.default_rng([seed, i]) for i in range(n)]
    for i in range(n):
        fill_state(dist, st, i, rngs[i], vessel, period)
    return st, rngs


def _arrays(st: DisturbanceState) -> dict[str, np.ndarray]:
    return {f: getattr(st, f).copy() for f in st.__dataclass_fields__}


def _at_times(st: DisturbanceState, t: np.ndarray, t_k: np.ndarray | float) -> np.ndarray:
    """Vehicle 0's τ_w at many times ``t`` (periods starting at ``t_k``), shape (len(t), 3)."""
    big = DisturbanceState(*(np.repeat(getattr(st, f)[:1], t.size, 0) for f in st.__dataclass_fields__))
    return big.force(t, np.broadcast_to(np.asarray(t_k, dtype=float), t.shape).copy())


def test_force_rejects_times_of_the_wrong_length():
    """DisturbanceState.force takes one time per vehicle; other shapes raise instead of reading past the arrays."""
    st, _ = _state(PaperDisturbance(), n=2)
    with pytest.raises(ValueError, match="shape"):
        st.force(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match="shape"):
        st.force(np.zeros(2), np.zeros(1))


def test_paper_disturbance_formula():
    """PaperDisturbance is τ_w = 0.5 M [1.5 + sin t, 1.5 + cos t, 1.5 + sin t]ᵀ of §5, for any vessel."""
    t = np.linspace(0.0, 40.0, 301)
    for vessel in (PAPER_TABLE1, SKJETNE_2004):
        st, _ = _state(PaperDisturbance(), vessel=vessel, n=t.size)
        # The §5 load is a pure function of t: the period start t_k does not matter.
        f = st.force(t, t - 0.013)
        expected = 0.5 * (vessel.mass_matrix() @ np.stack([1.5 + np.sin(t), 1.5 + np.cos(t), 1.5 + np.sin(t)])).T
        np.testing.assert_allclose(f, expected, rtol=1e-13, atol=1e-12)
    # The magnitude is 6 to 43 N (docs/paper-notes.md).
    f = st.force(t, t)[:, :2]
    assert 6.0 < np.abs(f).min() and np.abs(f).max() < 44.0


def test_no_disturbance_is_zero_and_constant_is_constant():
    """NoDisturbance gives τ_w ≡ 0; ConstantDisturbance gives scale·force at every time."""
    t = np.linspace(0, 100, 7)
    st, _ = _state(NoDisturbance(), n=t.size)
    np.testing.assert_array_equal(st.force(t, t), 0.0)
    st, _ = _state(ConstantDisturbance(scale=2.0, force=(1.0, -0.5, 0.25)), n=t.size)
    np.testing.assert_allclose(st.force(t, t), np.tile([2.0, -1.0, 0.5], (t.size, 1)), atol=1e-15)


@pytest.mark.parametrize(
    "cls", [PaperDisturbance, ConstantDisturbance, GaussMarkovDisturbance, WaveDisturbance], ids=lambda c: c.name
)
def test_scale_multiplies_force_linearly(cls):
    """τ_w(scale = s) = s · τ_w(scale = 1) for every model (same seed), including s = 0."""
    t = np.linspace(0.0, 30.0, 50)
    st1, _ = _state(cls(scale=1.0), seed=3, n=t.size)
    base = st1.force(t, t - 0.01)
    assert np.abs(base).max() > 0.01
    for s in (0.0, 0.37, 2.5):
        sts, _ = _state(cls(scale=s), seed=3, n=t.size)
        np.testing.assert_allclose(sts.force(t, t - 0.01), s * base, rtol=1e-12, atol=1e-14)


def test_registry_names():
    """Every disturbance model is registered under its name."""
    assert set(DISTURBANCES) == {"none", "paper", "constant", "gauss-markov", "wave"}
    for name, cls in DISTURBANCES.items():
        assert cls.name == name


# -- Gauss-Markov ----------------------------------------------------------------------------------


def _tight(std, time_constant, hold):
    """A Gauss-Markov load whose max_rate is exactly the smallest one construction accepts."""
    probe = GaussMarkovDisturbance(std=std, time_constant=time_constant, hold=hold, max_rate=(1e9,) * 3)
    return GaussMarkovDisturbance(
        std=std, time_constant=time_constant, hold=hold, max_rate=tuple(5.0 * probe.forcing_std(hold) + 1e-12)
    )


CLIPPED = _tight((0.5, 0.5, 0.2), (2.0, 5.0, 1.0), H)


def test_gauss_markov_refuses_a_rate_bound_that_cannot_carry_its_std():
    """A max_rate too small for the std (the forcing would clip most of the time) fails at construction."""
    with pytest.raises(ValueError, match=r"GaussMarkovDisturbance\.max_rate .* too small"):
        GaussMarkovDisturbance(std=(5.0, 5.0, 2.0), time_constant=(2.0, 5.0, 1.0), max_rate=(0.5, 0.2, 0.1))


def _gm_path(dist, periods, seed=0, samples=10):
    """Force sampled ``samples`` times inside each period (both ends included), over ``periods`` periods."""
    st, rngs = _state(dist, seed=seed)
    s = np.linspace(0.0, H, samples + 1)
    rows = []
    for k in range(periods):
        tk = k * H
        rows.append(_at_times(st, tk + s, tk))
        st.advance(H, rngs)
    return np.array(rows), s  # (periods, samples + 1, 3)


def test_gauss_markov_continuous_across_periods():
    """The held-forcing Gauss-Markov load is continuous: its value at the end of period k equals the start of k+1."""
    f, _ = _gm_path(GaussMarkovDisturbance(), 300)
    np.testing.assert_allclose(f[:-1, -1], f[1:, 0], rtol=0, atol=1e-12)
    # and it does move (the test is not vacuous)
    assert np.ptp(f[:, 0, 0]) > 1e-3


@pytest.mark.parametrize(
    "dist",
    [
        GaussMarkovDisturbance(),
        # The tightest rate bound construction accepts (2.5 forcing stds), so clipping does happen.
        CLIPPED,
        GaussMarkovDisturbance(scale=3.0, mean=(1.0, -1.0, 0.2)),
    ],
    ids=["default", "clipped", "scaled"],
)
def test_gauss_markov_rate_bounded(dist):
    """|dτ_w/dt| ≤ scale·max_rate within and across periods (ḃ = -b/T + w with |b| ≤ T w_max, |w| ≤ w_max)."""
    f, s = _gm_path(dist, 500, samples=8)
    flat = np.concatenate([f[:, :-1].reshape(-1, 3), f[-1:, -1]])  # one time grid of step H/8
    rate = np.abs(np.diff(flat, axis=0)) / (s[1] - s[0])
    bound = dist.scale * np.asarray(dist.max_rate)
    assert np.all(rate <= bound * (1 + 1e-9))
    if dist is CLIPPED:  # at the tightest accepted bound it is approached, so it is the one tested
        assert np.all(rate.max(axis=0) > 0.3 * bound)


def test_gauss_markov_state_stays_inside_clip():
    """The Gauss-Markov state never leaves |b| ≤ T·max_rate/2, which the rate bound relies on."""
    dist = CLIPPED
    st, rngs = _state(dist)
    lim = np.asarray(dist.time_constant) * np.asarray(dist.max_rate) / 2
    for _ in range(2000):
        st.advance(H, rngs)
        assert np.all(np.abs(st.gm_b[0]) <= lim * (1 + 1e-12))
        assert np.all(np.abs(st.gm_w[0]) <= np.asarray(dist.max_rate) / 2)


def _empirical_std(dist, n=8, steps=20000):
    st, rngs = _state(dist, n=n, seed=11)
    b = np.empty((steps, n, 3))
    for k in range(steps):
        st.advance(H, rngs)
        b[k] = st.gm_b
    return b.reshape(-1, 3).std(axis=0), b.reshape(-1, 3).mean(axis=0)


def test_gauss_markov_stationary_std():
    """With a non-binding rate bound the stationary std of b equals ``std`` (discretised first-order GM)."""
    dist = GaussMarkovDisturbance(std=(0.3, 0.6, 0.1), time_constant=(1.0, 1.0, 0.5), max_rate=(1e3, 1e3, 1e3), hold=H)
    std, mean = _empirical_std(dist)
    np.testing.assert_allclose(std, dist.std, rtol=0.1)
    assert np.all(np.abs(mean) < 0.3 * np.asarray(dist.std))


def test_gauss_markov_default_parameters_reach_documented_std():
    """With its default parameters (forcing held 2 s) the load has the documented stationary std."""
    dist = GaussMarkovDisturbance()
    std, _ = _empirical_std(dist, n=16, steps=40000)
    np.testing.assert_allclose(std, dist.std, rtol=0.25)


def test_gauss_markov_adds_mean():
    """The Gauss-Markov load is G(mean + b): its long-run average is scale·mean."""
    dist = GaussMarkovDisturbance(scale=2.0, mean=(1.0, -0.5, 0.2), std=(0.1, 0.1, 0.05), time_constant=(0.5,) * 3,
                                  max_rate=(1e3,) * 3)  # fmt: skip
    st, rngs = _state(dist)
    acc = np.zeros(3)
    for k in range(5000):
        acc += st.force(np.array([k * H]), np.array([k * H]))[0]
        st.advance(H, rngs)
    np.testing.assert_allclose(acc / 5000, [2.0, -1.0, 0.4], atol=0.05)


# -- waves -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_wave_rms(seed):
    """The wave load has per-axis RMS ``rms`` about its mean (K sinusoids of amplitude rms·sqrt(2/K))."""
    dist = WaveDisturbance(rms=(0.5, 0.8, 0.2), mean=(0.1, 0.0, -0.05), n_components=6)
    t = np.arange(0.0, 4000.0, 0.25)
    st = DisturbanceState.zeros(1)
    fill_state(dist, st, 0, np.random.default_rng(seed), PAPER_TABLE1, H)
    f = _at_times(st, t, t)
    np.testing.assert_allclose(f.mean(axis=0), dist.mean, atol=0.05)
    np.testing.assert_allclose(np.sqrt(((f - np.asarray(dist.mean)) ** 2).mean(axis=0)), dist.rms, rtol=0.12)
    # Frequencies stay inside omega_range.
    k = dist.n_components
    assert np.all((st.omega[0, :k] >= 0.5) & (st.omega[0, :k] <= 1.5))
    np.testing.assert_array_equal(st.amp[0, k:], 0.0)


# -- seeding ---------------------------------------------------------------------------------------


@pytest.mark.parametrize("dist", [GaussMarkovDisturbance(), WaveDisturbance()], ids=["gm", "wave"])
def test_same_seed_identical_arrays(dist):
    """Random parts come only from the generator passed in: equal seeds give identical arrays, others differ."""
    a, ra = _state(dist, seed=5)
    b, rb = _state(dist, seed=5)
    c, rc = _state(dist, seed=6)
    for _ in range(50):
        for st, r in ((a, ra), (b, rb), (c, rc)):
            st.advance(H, r)
    arr_a, arr_b, arr_c = _arrays(a), _arrays(b), _arrays(c)
    for k in arr_a:
        np.testing.assert_array_equal(arr_a[k], arr_b[k])
    random_fields = ("gm_b", "gm_w") if isinstance(dist, GaussMarkovDisturbance) else ("omega", "phase")
    assert any(not np.array_equal(arr_a[k], arr_c[k]) for k in random_fields)


def test_fill_resets_previous_contents():
    """Filling a vehicle overwrites every array, so no state of a previous model survives a reset."""
    st, rngs = _state(WaveDisturbance())
    fill_state(GaussMarkovDisturbance(), st, 0, rngs[0], PAPER_TABLE1, H)
    fill_state(NoDisturbance(), st, 0, rngs[0], PAPER_TABLE1, H)
    fresh = DisturbanceState.zeros(1)
    for k, v in _arrays(fresh).items():
        np.testing.assert_array_equal(getattr(st, k), v, err_msg=k)


def test_fill_leaves_other_vehicles_alone():
    """Filling vehicle i of a batch does not touch vehicle j's arrays."""
    st, _ = _state(WaveDisturbance(), n=2)
    before = {k: v[1].copy() for k, v in _arrays(st).items()}
    fill_state(PaperDisturbance(), st, 0, np.random.default_rng(0), PAPER_TABLE1, H)
    for k, v in before.items():
        np.testing.assert_array_equal(getattr(st, k)[1], v, err_msg=k)


# -- the per-kind specialisation of the parametric form -----------------------------------------

from usv_gym.disturbances import (  # noqa: E402
    DK_CONSTANT,
    DK_GAUSS_MARKOV,
    DK_GENERAL,
    DK_NONE,
    DK_SINE1,
    DK_WAVE,
    disturbance_at,
    disturbance_kinds,
)

_KIND_CASES = [
    (NoDisturbance(), DK_NONE, 0),
    (PaperDisturbance(), DK_SINE1, 1),
    (PaperDisturbance(scale=0.0), DK_NONE, 1),
    (ConstantDisturbance(force=(1.0, -2.0, 0.3)), DK_CONSTANT, 0),
    (GaussMarkovDisturbance(mean=(0.5, 0.0, 0.1)), DK_GAUSS_MARKOV, 0),
    (WaveDisturbance(n_components=3), DK_WAVE, 3),
    (WaveDisturbance(n_components=8, rms=(0.0, 0.4, 0.1)), DK_WAVE, 8),
    (WaveDisturbance(n_components=1), DK_WAVE, 1),  # one slot, axes 1 and 3 not in phase
]


@pytest.mark.parametrize(("dist", "kind", "slots"), _KIND_CASES)
def test_kind_read_from_arrays(dist, kind, slots):
    """Each model's arrays are classified as the specialisation whose left-out terms are zero."""
    st, _ = _state(dist, seed=3)
    k, s = disturbance_kinds(st)
    assert (int(k[0]), int(s[0])) == (kind, slots)


def _general_state(seed: int) -> DisturbanceState:
    """Sinusoids in slots 0-4 and a Gauss-Markov state at once (no model makes this; the arrays can)."""
    st, _ = _state(WaveDisturbance(n_components=5, mean=(0.2, -0.1, 0.05)), seed=seed)
    rng = np.random.default_rng(seed)
    st.gm_T[0] = (5.0, 10.0, 20.0)
    st.gm_b[0] = rng.normal(size=3)
    st.gm_w[0] = rng.normal(size=3) * 0.1
    st.gm_sigma_w[0] = 0.1
    st.G[0] = rng.normal(size=(3, 3))
    return st


@pytest.mark.parametrize("case", [*range(len(_KIND_CASES)), "general"])
def test_specialised_equals_general_form(case):
    """disturbance_at (per kind) gives exactly the general form's τ_w = G[c + Σ a sin(ωt+φ) + b(t)]
    at stage times over many periods, for every kind including the general one."""
    if case == "general":
        st = _general_state(7)
        assert disturbance_kinds(st)[0][0] == DK_GENERAL
    else:
        st, rngs = _state(_KIND_CASES[case][0], seed=5)
        st.advance(H, rngs)  # a Gauss-Markov state away from its initial draw
    kind, slots = disturbance_kinds(st)
    t = np.random.default_rng(1).uniform(0.0, 200.0, 300)
    t_k = t - np.random.default_rng(2).uniform(0.0, H, 300)
    s = t - t_k  # the time into the period exactly as the general form's caller forms it
    want = _at_times(st, t, t_k)
    got = np.array([disturbance_at(kind[0], slots[0], 0, ti, si, st.G, st.c, st.amp, st.omega, st.phase,
                                   st.gm_T, st.gm_b, st.gm_w) for ti, si in zip(t, s, strict=True)])  # fmt: skip
    np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("case", [*range(len(_KIND_CASES)), "general"])
def test_per_kind_rk4_equals_general_rk4(case):
    """The plant's RK4 with the disturbance evaluated per kind gives, over many periods with 1
    and 4 substeps, exactly the state of the RK4 that evaluates the general form in every stage."""
    from usv_gym.dynamics import plant_kernel

    if case == "general":
        st = _general_state(11)
    else:
        st, rngs = _state(_KIND_CASES[case][0], seed=9)
        st.advance(H, rngs)
    kind, slots = disturbance_kinds(st)
    general = np.full_like(kind, DK_GENERAL)
    general_slots = np.full_like(slots, 8)  # every slot, the zero ones included
    P = PAPER_TABLE1.packed()[None]
    rng = np.random.default_rng(4)
    for substeps in (1, 4):
        eta, nu = np.array([[0.3, -0.2, 0.4]]), np.array([[0.2, 0.05, -0.1]])
        eta2, nu2 = eta.copy(), nu.copy()
        for k in range(40):
            tau = rng.uniform(-3.0, 3.0, (1, 2))
            t0 = np.array([k * H])
            args = (st.G, st.c, st.amp, st.omega, st.phase, st.gm_T, st.gm_b, st.gm_w)
            plant_kernel(eta, nu, tau, t0, H, substeps, P, kind, slots, *args)
            plant_kernel(eta2, nu2, tau, t0, H, substeps, P, general, general_slots, *args)
        np.testing.assert_array_equal(eta, eta2)
        np.testing.assert_array_equal(nu, nu2)


def test_paired_plant_equals_one_vehicle_at_a_time():
    """Vehicles under the paper's load are integrated two at a time (rk4_sine1_pair): a batch of
    them, an odd count among other kinds, ends exactly where each vehicle integrated alone does."""
    from usv_gym.dynamics import plant_kernel

    dists = [PaperDisturbance(), PaperDisturbance(scale=2.0), WaveDisturbance(n_components=3), PaperDisturbance(),
             ConstantDisturbance(force=(1.0, 0.0, 0.2)), PaperDisturbance(scale=0.5), PaperDisturbance()]  # fmt: skip
    n = len(dists)
    st = DisturbanceState.zeros(n)
    for i, d in enumerate(dists):
        fill_state(d, st, i, np.random.default_rng(i), PAPER_TABLE1, H)
    kind, slots = disturbance_kinds(st)
    assert (kind == DK_SINE1).sum() == 5
    rng = np.random.default_rng(8)
    P = np.tile(PAPER_TABLE1.packed(), (n, 1))
    eta, nu = rng.normal(0.0, 0.5, (n, 3)), rng.normal(0.0, 0.2, (n, 3))
    alone = [(eta[i : i + 1].copy(), nu[i : i + 1].copy()) for i in range(n)]
    args = (st.G, st.c, st.amp, st.omega, st.phase, st.gm_T, st.gm_b, st.gm_w)
    for k in range(30):
        tau = rng.uniform(-3.0, 3.0, (n, 2))
        t0 = np.full(n, k * H)
        plant_kernel(eta, nu, tau, t0, H, 4, P, kind, slots, *args)
        for i in range(n):
            sub = tuple(a[i : i + 1] for a in args)
            plant_kernel(
                *alone[i], tau[i : i + 1], t0[i : i + 1], H, 4, P[i : i + 1], kind[i : i + 1], slots[i : i + 1], *sub
            )
    np.testing.assert_array_equal(eta, np.concatenate([a[0] for a in alone]))
    np.testing.assert_array_equal(nu, np.concatenate([a[1] for a in alone]))
