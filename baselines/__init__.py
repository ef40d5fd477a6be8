"""The controllers of Dai, He and Lin (2019) as reference policies: MBC (§3) and ANNC (§4)."""

from baselines.annc import ANNC, ANNCParams
from baselines.mbc import MBC, MBCParams
from baselines.policy import ReferenceController, read_env

CONTROLLERS = {"mbc": MBC, "annc": ANNC}

__all__ = ["MBC", "MBCParams", "ANNC", "ANNCParams", "ReferenceController", "read_env", "CONTROLLERS"]
