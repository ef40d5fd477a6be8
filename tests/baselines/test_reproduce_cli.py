"""The reproduction's verdict on a horizon that ends before the steady window: the steady-state
claim is not checked (``None``, exit 0), never reported as failed."""

from __future__ import annotations

import json

from baselines.reproduce import T_STEADY, main


def test_a_short_horizon_leaves_the_steady_claim_unchecked(tmp_path, capsys):
    assert main(["--out", str(tmp_path), "--horizon", "4", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert f"not checked: the horizon ends before t > {T_STEADY:g} s" in out
    res = json.loads((tmp_path / "results.json").read_text())
    for c in res["controllers"].values():
        assert c["claims"] == {"never_violated": True, "steady_state_claims": None}
