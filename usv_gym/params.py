"""Vessel parameters of CyberShip II (Table 1 of Dai, He and Lin 2019, read as docs/paper-notes.md gives it).

The hydrodynamic coefficients follow the SNAME notation of the paper: ``X_udot`` is the added mass
``X_u̇`` and so on.  All quantities are SI.  The derived quantities ``m11 .. m33`` and ``mbar33``
are those of eq. (1) and (11).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["VesselParams", "PAPER_TABLE1", "SKJETNE_2004", "VESSELS", "N_PACKED"]


@dataclass(frozen=True)
class VesselParams:
    """CyberShip II rigid-body, added-mass and damping coefficients (SI units).

    Defaults are the paper's Table 1 as docs/paper-notes.md reads it. Every field must be finite; ``m``,
    ``I_z`` and the derived ``m11, m22, m33, mbar33`` must be positive.
    """

    m: float = 23.8  # kg, rigid-body mass
    L: float = 1.255  # m, length (used for drawing only)
    I_z: float = 1.76  # kg m^2, yaw moment of inertia
    x_g: float = 0.046  # m, x_b coordinate of the centre of gravity
    X_udot: float = -2.0  # kg, surge added mass
    Y_vdot: float = -10.0  # kg, sway added mass
    Y_rdot: float = 0.0  # kg m, sway-yaw added mass
    N_vdot: float = 0.0  # kg m, yaw-sway added mass (zero in every public source)
    N_rdot: float = -1.0  # kg m^2, yaw added inertia
    X_u: float = -0.7225  # kg/s
    X_uu: float = -1.3274  # kg/m, X_|u|u
    X_uuu: float = -5.8664  # kg s/m^2
    Y_v: float = -0.8612  # kg/s
    Y_vv: float = -36.2823  # kg/m, Y_|v|v
    Y_rv: float = -0.805  # kg, Y_|r|v
    Y_r: float = 0.1079  # kg m/s
    Y_vr: float = -0.845  # kg, Y_|v|r
    Y_rr: float = -3.450  # kg m, Y_|r|r
    N_v: float = 0.1052  # kg m/s
    N_vv: float = 5.0437  # kg, N_|v|v
    N_rv: float = 0.130  # kg m, N_|r|v
    N_r: float = -1.900  # kg m^2/s
    N_vr: float = 0.080  # kg m, N_|v|r
    N_rr: float = -0.750  # kg m^2, N_|r|r

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"VesselParams.{f.name} must be a finite number, got {value!r}")
        for name in ("m", "L", "I_z"):
            if getattr(self, name) <= 0:
                raise ValueError(f"VesselParams.{name} must be > 0, got {getattr(self, name)!r}")
        for name in ("m11", "m22", "m33", "mbar33"):
            if getattr(self, name) <= 0:
                raise ValueError(
                    f"VesselParams derived {name} = {getattr(self, name)!r} must be > 0 "
                    "(check the added-mass coefficients)"
                )
        if self.Y_rdot != self.N_vdot:
            # Eq. (1) uses one symmetric entry m23 = m32 = m x_g - Y_rdot.
            raise ValueError(
                f"VesselParams.N_vdot ({self.N_vdot!r}) must equal Y_rdot ({self.Y_rdot!r}): "
                "the model of eq. (1) has a symmetric mass matrix"
            )

    # -- derived quantities of eq. (1) --------------------------------------------------------
    @property
    def m11(self) -> float:
        """``m - X_u̇`` (kg)."""
        return self.m - self.X_udot

    @property
    def m22(self) -> float:
        """``m - Y_v̇`` (kg)."""
        return self.m - self.Y_vdot

    @property
    def m23(self) -> float:
        """``m x_g - Y_ṙ`` (kg m), equal to ``m32``."""
        return self.m * self.x_g - self.Y_rdot

    @property
    def m33(self) -> float:
        """``I_z - N_ṙ`` (kg m^2)."""
        return self.I_z - self.N_rdot

    @property
    def mbar33(self) -> float:
        """``m22 m33 - m23^2`` of eq. (11)."""
        return self.m22 * self.m33 - self.m23**2

    def mass_matrix(self) -> np.ndarray:
        """The inertia matrix ``M`` of eq. (1), shape (3, 3)."""
        return np.array([[self.m11, 0.0, 0.0], [0.0, self.m22, self.m23], [0.0, self.m23, self.m33]])

    def packed(self) -> np.ndarray:
        """The coefficients as the flat float64 vector the compiled kernels read.

        Order: ``m11, m22, m23, m33, X_u, X_uu, X_uuu, Y_v, Y_vv, Y_rv, Y_r, Y_vr, Y_rr,
        N_v, N_vv, N_rv, N_r, N_vr, N_rr``.
        """
        return np.array(
            [
                self.m11, self.m22, self.m23, self.m33,
                self.X_u, self.X_uu, self.X_uuu,
                self.Y_v, self.Y_vv, self.Y_rv, self.Y_r, self.Y_vr, self.Y_rr,
                self.N_v, self.N_vv, self.N_rv, self.N_r, self.N_vr, self.N_rr,
            ],
            dtype=np.float64,
        )  # fmt: skip

    def scaled_damping(self, factor: float) -> VesselParams:
        """A copy with every damping coefficient multiplied by ``factor`` (model mismatch)."""
        if not math.isfinite(factor) or factor <= 0:
            raise ValueError(f"damping factor must be finite and > 0, got {factor!r}")
        names = [f.name for f in dataclasses.fields(self) if f.name[0] in "XYN" and "dot" not in f.name]
        return dataclasses.replace(self, **{n: getattr(self, n) * factor for n in names})


N_PACKED = 19

#: The paper's Table 1 (the project's default).
PAPER_TABLE1 = VesselParams()

#: Skjetne, Smogeli and Fossen (2004): the better-known CyberShip II set. Its symmetric damping
#: part is indefinite at low speed (docs/paper-notes.md), so energy need not decay monotonically with it.
SKJETNE_2004 = dataclasses.replace(PAPER_TABLE1, Y_v=-0.88965, Y_vv=-36.47287, Y_r=-7.250, N_v=0.03130, N_vv=3.95645)

VESSELS: dict[str, VesselParams] = {"paper": PAPER_TABLE1, "skjetne2004": SKJETNE_2004}
