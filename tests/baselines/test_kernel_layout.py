"""The controllers' packed arrays (baselines.kernels: C, O, the model row M, the sample terms T,
the state Z): each layout tiles its array, and a controller's named attributes are views of the
named columns of the arrays its compiled step reads."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from baselines import ANNC, MBC
from baselines import kernels as BK

LAYOUTS = [
    ("C", BK.C_FIELDS, BK.C_COLS),
    ("O", BK.O_FIELDS, BK.O_COLS),
    ("M", BK.M_FIELDS, BK.M_COLS),
    ("T", BK.T_FIELDS, BK.N_TERMS),
]


@pytest.mark.parametrize(("prefix", "fields", "width"), LAYOUTS, ids=[a[0] for a in LAYOUTS])
def test_controller_fields_tile_their_arrays(prefix, fields, width):
    """The widths add up, no two fields overlap, and each constant is its field's first column
    (``_END`` one past the last)."""
    assert sum(w for _, _, w in fields) == width
    owner = np.full(width, -1)
    for j, (name, start, w) in enumerate(fields):
        assert (owner[start : start + w] == -1).all(), f"{prefix}.{name} overlaps another field"
        owner[start : start + w] = j
        const = f"{prefix}_{name.upper()}"
        assert getattr(BK, const) == start, const
        if w > 1:
            assert getattr(BK, const + "_END") == start + w, const
    assert (owner >= 0).all()


@pytest.mark.parametrize("cls", [MBC, ANNC])
def test_controller_attributes_are_views_of_its_packed_arrays(cls):
    """After a few steps on two vehicles, ``state``, ``terms``, ``t_prev`` are the columns of ``Z``
    (the state's width is the controller's, the terms follow it), ``M``, ``ref_par``,
    ``ref_ext``, ``scale`` those of ``C``, the diagnostics read ``O`` by name, and ``kernel_args()``
    hands out the arrays themselves."""
    venv = gym.make_vec("UnderactuatedUSV-v0", num_envs=2, vectorization_mode="vector_entry_point")
    ctrl = cls(venv)
    obs, _ = venv.reset(seed=3)
    for _ in range(3):
        obs, *_ = venv.step(ctrl.predict(obs)[0])
    ctrl.predict(obs)  # a sample of the current measurement
    Z, C = ctrl.Z, ctrl.C
    nx, nt = ctrl.n_state, ctrl.n_terms
    assert Z.shape == (2, BK.Z_STATE + nx + nt) and C.shape == (2, BK.C_COLS)
    for attr, cols in (
        (ctrl.t_prev, Z[:, BK.Z_T_PREV]),
        (ctrl.state, Z[:, BK.Z_STATE : BK.Z_STATE + nx]),
        (ctrl.terms, Z[:, BK.Z_STATE + nx :]),
        (ctrl.M, C[:, BK.C_M : BK.C_M_END]),
        (ctrl.ref_par, C[:, BK.C_REF_PAR : BK.C_REF_PAR_END]),
        (ctrl.ref_ext, C[:, BK.C_REF_EXT : BK.C_REF_EXT_END]),
        (ctrl.scale, C[:, BK.C_SCALE : BK.C_SCALE_END]),
    ):
        assert attr.shape == cols.shape and attr.strides == cols.strides
        assert attr.__array_interface__["data"] == cols.__array_interface__["data"]
    np.testing.assert_array_equal(ctrl.t_prev, venv.engine.t)  # sampled at the engine's time
    s = venv.base_scenario
    np.testing.assert_array_equal(ctrl.scale, np.tile(s.actuator.scale, (2, 1)))
    m = s.controller_model
    np.testing.assert_array_equal(ctrl.M[:, BK.M_P : BK.M_P_END], np.tile(m.packed(), (2, 1)))
    np.testing.assert_array_equal(ctrl.M[:, BK.M_MB33], m.mbar33)
    np.testing.assert_array_equal(ctrl.diagnostics["beta"], ctrl.state[:, 0])
    args = ctrl.kernel_args()
    assert args[:3] == ((True, None) if ctrl.kind == 0 else (None, True)) + (ctrl.substeps,)  # typed markers
    assert all(a is b for a, b in zip(args[3:], (ctrl.q, ctrl.x0, ctrl.c1, ctrl.c2, ctrl.ref_kind, C, ctrl.bnd, Z),
                                      strict=True))  # fmt: skip
    assert (ctrl.c1.shape[0], ctrl.c2.shape[0]) == (ctrl.n1, ctrl.n2)  # the step reads n1, n2 off the centres


@pytest.mark.parametrize("cls", [MBC, ANNC])
def test_controller_pickled_before_the_packed_state_still_loads(cls):
    """A controller pickled when its state, sample terms and sample times were arrays of their own
    (and ``M``, ``ref_par``, ``ref_ext``, ``scale`` attributes) loads into one ``Z`` holding
    them, and its next sample is the live controller's, float for float."""
    env = gym.make("UnderactuatedUSV-v0")
    ctrl = cls(env)
    obs, _ = env.reset(seed=4)
    for _ in range(3):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    old = dict(ctrl.__dict__)
    Z = old.pop("Z")
    nx = ctrl.n_state
    old.update(t_prev=Z[:, BK.Z_T_PREV].copy(), state=Z[:, BK.Z_STATE : BK.Z_STATE + nx].copy(),
               terms=Z[:, BK.Z_STATE + nx :].copy(), M=ctrl.M.copy(), ref_par=ctrl.ref_par.copy(),
               ref_ext=ctrl.ref_ext.copy(), scale=ctrl.scale.copy())  # fmt: skip
    loaded = cls.__new__(cls)
    loaded.__setstate__({k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in old.items()})
    np.testing.assert_array_equal(loaded.Z, Z)
    assert "state" not in loaded.__dict__ and loaded.state.base is not None
    np.testing.assert_array_equal(loaded.predict(obs)[0], ctrl.predict(obs)[0])
    np.testing.assert_array_equal(loaded.Z, ctrl.Z)


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_views_stay_views_of_the_packed_arrays_across_copies(how):
    """A controller copied mid-episode (pickled with its env, or deep-copied) continues with the
    original's actions under a user reference: its named attributes are views of ``C`` and ``Z``
    computed on access, so writing the user reference's values (``ref_ext``) reaches the array
    the compiled step reads.  (Stored as attributes, the views were copied apart from ``C`` and
    the copy read the reference's values of the moment it was copied, for good.)"""
    import copy
    import pickle

    from tests.baselines.test_closed_loop import _circle
    from usv_gym.references import UserReference

    env = gym.make("UnderactuatedUSV-v0", terminate_on_violation=False, reference=UserReference(fn=_circle),
                   eta0=(0.5, -0.5, 0.1))  # fmt: skip
    ctrl = MBC(env)
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        obs, *_ = env.step(ctrl.predict(obs)[0])
    if how == "pickle":
        env2, ctrl2 = pickle.loads(pickle.dumps((env, ctrl)))
    else:
        env2, ctrl2 = copy.deepcopy((env, ctrl))
    assert np.shares_memory(ctrl2.ref_ext, ctrl2.C) and np.shares_memory(ctrl2.state, ctrl2.Z)
    obs2 = obs.copy()
    for _ in range(30):
        a, b = ctrl.predict(obs)[0], ctrl2.predict(obs2)[0]
        np.testing.assert_array_equal(a, b)
        obs, *_ = env.step(a)
        obs2, *_ = env2.step(b)
