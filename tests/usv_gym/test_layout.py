"""The packed arrays' columns (usv_gym.layout): each array's fields tile it exactly, the names
say what the fields say, and the engine's named attributes are those columns of its arrays."""

from __future__ import annotations

import numpy as np
import pytest

from usv_gym import core, layout
from usv_gym.core import OBS_LAYOUT, Engine, RewardWeights
from usv_gym.disturbances import MAX_SINES
from usv_gym.scenarios import SensorNoise, get_scenario

#: (prefix of the constants, the fields, the width constant's name)
ARRAYS = [
    ("S", layout.S_FIELDS, "S_COLS"),
    ("F", layout.F_FIELDS, "F_COLS"),
    ("I", layout.I_FIELDS, "I_COLS"),
    ("W", layout.W_FIELDS, "W_COLS"),
    ("X", layout.X_FIELDS, "X_COLS"),
    ("MISC", layout.MISC_FIELDS, "MISC_COLS"),
    ("R", layout.R_FIELDS, "N_REPORT"),
    ("OBS", layout.OBS_FIELDS, "OBS_DIM"),
]
#: The report's constants predate the layout; these are the fields whose names they abbreviate.
R_NAMES = {"eta_m": "R_ETAM", "nu_m": "R_NUM"}


def _const(prefix: str, field: str) -> str:
    if prefix == "R" and field in R_NAMES:
        return R_NAMES[field]
    return f"{prefix}_{field.upper()}"


@pytest.mark.parametrize(("prefix", "fields", "width"), ARRAYS, ids=[a[0] for a in ARRAYS])
def test_fields_tile_the_array(prefix, fields, width):
    """The widths add up to the array's width and every column belongs to exactly one field (so
    no two fields overlap and none is left out)."""
    total = getattr(layout, width)
    assert sum(w for _, _, w in fields) == total
    owner = np.full(total, -1)
    for j, (name, start, w) in enumerate(fields):
        assert w >= 1 and 0 <= start and start + w <= total, name
        assert (owner[start : start + w] == -1).all(), f"{prefix}.{name} overlaps another field"
        owner[start : start + w] = j
    assert (owner >= 0).all()
    assert [s for _, s, _ in fields] == sorted(s for _, s, _ in fields)


@pytest.mark.parametrize(("prefix", "fields", "width"), ARRAYS, ids=[a[0] for a in ARRAYS])
def test_constants_name_the_fields(prefix, fields, width):
    """Each field's module constant is its first column, and a wider field's ``_END`` one past its
    last: the names the kernels use are the declared fields, nothing else."""
    for name, start, w in fields:
        const = _const(prefix, name)
        assert getattr(layout, const) == start, const
        if w > 1:
            assert getattr(layout, const + "_END") == start + w, const
        else:
            assert not hasattr(layout, const + "_END"), const


def test_report_columns_are_the_documented_ones():
    """The report's column numbers are those the env's infos and the recorded fixtures were written
    against (the layout moved them to one place without renumbering any)."""
    assert (core.R_E, core.R_MARGIN, core.R_Z, core.R_NE, core.R_LOW, core.R_UP, core.R_REF) == (0, 3, 6, 9, 12, 15, 18)
    assert (core.R_VIOL, core.R_COST, core.R_TRACK, core.R_EFFORT, core.R_VIOLPEN, core.R_REWARD, core.R_FAULT) == (
        27, 28, 29, 30, 31, 32, 33)  # fmt: skip
    assert (core.R_ETA, core.R_NU, core.R_ETAM, core.R_NUM, core.R_TAU, core.R_T, core.N_REPORT) == (
        34, 37, 40, 43, 46, 48, 49)  # fmt: skip


def test_observation_blocks_match_obs_layout():
    """The observation's blocks (``OBS_*``) sit where ``OBS_LAYOUT`` documents their elements."""
    assert len(OBS_LAYOUT) == layout.OBS_DIM == core.OBS_DIM
    names = [row[0] for row in OBS_LAYOUT]
    firsts = {"OBS_NE": "n_e1", "OBS_Z": "z_1", "OBS_NU": "u", "OBS_NU_D": "u_d", "OBS_LOW": "e_low_1",
              "OBS_UP": "e_up_1", "OBS_E_B": "e_b1", "OBS_E3": "e_3"}  # fmt: skip
    for field, first in firsts.items():
        assert names[getattr(layout, field)] == first, field


def _engine() -> Engine:
    """Two vehicles whose every packed field holds distinct, non-zero numbers after the reset
    (noise, a Gauss-Markov load, a user-free built-in reference), then one step."""
    scen = [
        get_scenario("cybership-lab", noise=SensorNoise(eta_std=(0.01, 0.02, 0.03), nu_std=(0.04, 0.05, 0.06))),
        get_scenario("paper", substeps=2),
    ]
    e = Engine(scen, reward=RewardWeights(tracking=1.5, effort=0.25, violation=7.0), max_speed=50.0)
    rngs = [np.random.default_rng(s) for s in (1, 2)]
    for i, s in enumerate(scen):
        e.reset_vehicle(i, s, rngs[i])
    e.step(np.array([[0.3, -0.2], [0.1, 0.4]]), rngs)
    return e


#: Field of an array -> where the engine names it: its own attribute, or one of its DisturbanceState.
DIST = {"gm_b", "gm_w", "gm_elapsed", "c", "gm_T", "gm_sigma_w", "gm_wmax", "gm_hold", "amp", "omega", "phase"}


@pytest.mark.parametrize("array", ["S", "F", "I", "W", "X"])
def test_engine_attributes_are_views_of_the_named_columns(array):
    """Every named attribute of the engine is the very memory of its field's columns in the packed
    array (a view, not a copy), and holds the same numbers; the fields without an attribute (the
    period's draws) are the only ones left."""
    e = _engine()
    packed = getattr(e, array)
    fields = getattr(layout, f"{array}_FIELDS")
    unnamed = []
    for name, start, w in fields:
        owner = e.dist if name in DIST else e
        if not hasattr(owner, name):
            unnamed.append(name)
            continue
        attr = getattr(owner, name)
        cols = packed[..., start] if w == 1 else packed[..., start : start + w]
        assert attr.shape == cols.shape, name
        assert np.shares_memory(attr, cols) and attr.__array_interface__["data"] == cols.__array_interface__["data"]
        assert attr.strides == cols.strides, name
        np.testing.assert_array_equal(attr, cols, err_msg=name)
    assert unnamed == (["noise_draw", "gm_draw"] if array == "X" else [])
    if array == "W":
        assert packed.shape[1] == MAX_SINES


def test_engine_arrays_have_the_layout_widths_and_kernel_args():
    """The engine allocates each packed array with its layout's width, ``misc`` holds the reward
    weights and the speed limit in their named columns, and ``kernel_args()`` hands out the arrays
    themselves (no copies) in the order the compiled step takes them."""
    e = _engine()
    assert e.S.shape == (2, layout.S_COLS) and e.F.shape == (2, layout.F_COLS) and e.I.shape == (2, layout.I_COLS)
    assert e.W.shape == (2, MAX_SINES, layout.W_COLS) and e.X.shape == (2, layout.X_COLS)
    assert e.obs.shape == (2, layout.OBS_DIM) and e.rep.shape == (2, layout.N_REPORT)
    assert list(e.misc[layout.MISC_WEIGHTS : layout.MISC_WEIGHTS_END]) == [1.5, 0.25, 7.0]
    assert e.misc[layout.MISC_MAX_SPEED] == 50.0 and e.misc.shape == (layout.MISC_COLS,)
    args = e.kernel_args()
    assert all(a is b for a, b in zip(args, (e.S, e.F, e.I, e.W, e.G, e.bnd, e.X, e.misc), strict=True))


def test_report_and_controller_input_read_the_named_columns():
    """The report row's copy of the state and the controller's measurement are the state's named
    columns (true and measured η, ν, the applied τ, the time)."""
    e = _engine()
    S, rep = e.S, e.rep
    for r, (s0, s1) in ((layout.R_ETA, (layout.S_ETA, layout.S_ETA_END)), (layout.R_NU, (layout.S_NU, layout.S_NU_END)),
                        (layout.R_ETAM, (layout.S_ETA_M, layout.S_ETA_M_END)),
                        (layout.R_NUM, (layout.S_NU_M, layout.S_NU_M_END)),
                        (layout.R_TAU, (layout.S_TAU, layout.S_TAU_END))):  # fmt: skip
        np.testing.assert_array_equal(rep[:, r : r + s1 - s0], S[:, s0:s1])
    np.testing.assert_array_equal(rep[:, layout.R_T], S[:, layout.S_T])
    ci = e.controller_input()
    np.testing.assert_array_equal(ci.t, S[:, layout.S_T])
    np.testing.assert_array_equal(ci.eta, S[:, layout.S_ETA_M : layout.S_ETA_M_END])
    np.testing.assert_array_equal(ci.nu, S[:, layout.S_NU_M : layout.S_NU_M_END])
    np.testing.assert_array_equal(ci.tau, S[:, layout.S_TAU : layout.S_TAU_END])
    assert not np.array_equal(ci.eta, e.eta)  # with noise the measurement is not the truth
