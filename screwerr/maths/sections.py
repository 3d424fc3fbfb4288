"""Section properties of beams: area and second moments, in library units (mm^2, mm^4).

Every section is given in its local frame: x along the beam, y and z across it (the
beam element's frame, docs/model.md section 6). ``Iy`` is the second moment about the
local y axis (bending in the x-z plane, deflection along z), ``Iz`` about the local z
axis, ``J`` the torsion constant (Saint-Venant), which equals the polar moment
``Iy + Iz`` for round and tubular sections only.

- ``round(d)``: a solid circle of diameter d: ``A = pi d^2 / 4``,
  ``Iy = Iz = pi d^4 / 64``, ``J = pi d^4 / 32``.
- ``tube(d, t)``: a circular tube of outer diameter d and wall t (``0 < t < d / 2``),
  inner diameter ``di = d - 2 t``: ``A = pi (d^2 - di^2) / 4``,
  ``Iy = Iz = pi (d^4 - di^4) / 64``, ``J = 2 Iy`` (exact for a circular tube, thick or
  thin).
- ``rect(b, h)``: a solid rectangle, ``b`` its width along the local y axis and ``h``
  its height along z: ``A = b h``, ``Iy = b h^3 / 12``, ``Iz = h b^3 / 12``, and the
  torsion constant by the series of Saint-Venant's solution (Timoshenko and Goodier,
  *Theory of Elasticity*, 3rd ed., section 109, eq. 168), with ``a >= c`` the long and
  short side:
  ``J = a c^3 / 3 * (1 - 192 / pi^5 * (c / a) * sum_{n = 1, 3, 5, ...} tanh(n pi a /
  (2 c)) / n^5)``, summed until the terms no longer change the result in double
  precision (a square gives ``0.1406 a^4``; a long thin strip tends to ``a c^3 / 3``).
- ``explicit(A, Iy, Iz, J)``: given as they are (a profile's catalogue values).

All functions raise :class:`ValueError` for dimensions that are not finite and positive,
or a tube wall that fills the tube (``t >= d / 2``: give ``round`` for a solid bar).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["SectionProps", "round_section", "tube_section", "rect_section",
           "explicit_section", "rect_torsion_constant"]


@dataclass(frozen=True)
class SectionProps:
    """Area ``A`` (mm^2), second moments ``Iy``, ``Iz`` and torsion constant ``J``
    (mm^4) of a beam section, in its local frame (x along the beam)."""

    A: float
    Iy: float
    Iz: float
    J: float
    shape: str = "explicit"


def _positive(**values: float) -> None:
    for name, v in values.items():
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")


def round_section(d: float) -> SectionProps:
    """A solid circular section of diameter ``d`` (mm)."""
    _positive(d=d)
    i = math.pi * d ** 4 / 64.0
    return SectionProps(math.pi * d * d / 4.0, i, i, 2.0 * i, "round")


def tube_section(d: float, t: float) -> SectionProps:
    """A circular tube of outer diameter ``d`` and wall thickness ``t`` (mm), ``t < d/2``."""
    _positive(d=d, t=t)
    if not t < d / 2.0:
        raise ValueError(f"the wall t = {t:g} mm is not thinner than the radius d/2 = "
                         f"{d / 2.0:g} mm (a solid bar is a round section)")
    di = d - 2.0 * t
    i = math.pi * (d ** 4 - di ** 4) / 64.0
    return SectionProps(math.pi * (d * d - di * di) / 4.0, i, i, 2.0 * i, "tube")


def rect_torsion_constant(b: float, h: float) -> float:
    """Saint-Venant's torsion constant of a solid ``b`` x ``h`` rectangle (mm^4), by the
    series of Timoshenko and Goodier (section 109): with ``a >= c`` the sides,
    ``J = a c^3 / 3 (1 - 192 c / (pi^5 a) sum_{n odd} tanh(n pi a / 2c) / n^5)``."""
    _positive(b=b, h=h)
    a, c = (b, h) if b >= h else (h, b)
    total = 0.0
    n = 1
    while True:
        term = math.tanh(n * math.pi * a / (2.0 * c)) / n ** 5
        new = total + term
        if new == total:
            break
        total = new
        n += 2
    return a * c ** 3 / 3.0 * (1.0 - 192.0 / math.pi ** 5 * (c / a) * total)


def rect_section(b: float, h: float) -> SectionProps:
    """A solid rectangle: width ``b`` along the local y axis, height ``h`` along z (mm)."""
    _positive(b=b, h=h)
    return SectionProps(b * h, b * h ** 3 / 12.0, h * b ** 3 / 12.0,
                        rect_torsion_constant(b, h), "rect")


def explicit_section(A: float, Iy: float, Iz: float, J: float) -> SectionProps:
    """A section given by its properties (mm^2, mm^4), each > 0."""
    _positive(A=A, Iy=Iy, Iz=Iz, J=J)
    return SectionProps(float(A), float(Iy), float(Iz), float(J), "explicit")
