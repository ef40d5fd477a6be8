"""Every fast path reproduces the recorded reference trajectories to 1e-12.

The fixture (``tests/fixtures/reference_trajectories.npz``) was recorded from the general
disturbance form and the array-staged RK4 plant; the cases cover each disturbance kind (none,
the paper's load, constant, Gauss-Markov, waves with 3 and 8 slots), 1, 2 and 4 RK4 substeps,
sensor noise, both controllers in the loop, the vector env with random scenarios and autoresets,
and both residual compositions.  The replay is the recording script itself, run on today's code.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.fixtures import make_reference_trajectories as ref

FIXTURE = np.load(ref.OUT)


def _check(out: dict, prefix: str) -> None:
    keys = sorted(k for k in FIXTURE.files if k.startswith(prefix))
    assert keys and sorted(k for k in out if k.startswith(prefix)) == keys
    for k in keys:
        want, got = FIXTURE[k], out[k]
        assert got.shape == want.shape and got.dtype == want.dtype, k
        if want.dtype.kind == "f":
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12, err_msg=k)
        else:
            np.testing.assert_array_equal(got, want, err_msg=k)


@pytest.mark.parametrize(
    ("prefix", "record"),
    [
        ("open/", ref.record_open_loop),
        ("closed/", ref.record_closed_loop),
        ("vector/", ref.record_vector),
        ("residual", ref.record_residual),
    ],
)
def test_reproduces_reference(prefix, record):
    """The plant (each disturbance kind), the closed loops and the residual compositions equal
    the recorded trajectories at 1e-12."""
    out: dict = {}
    record(out)
    _check(out, prefix)
