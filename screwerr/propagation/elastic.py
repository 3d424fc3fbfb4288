"""The elastic deflection under load, composed with the geometric error (MODEL.md 6).

Per pose the tool deflects by ``d = C(q) w(q)`` (tool-point form: dx, dy, dz in mm and
the rotation vector rx, ry, rz in rad, base axes).  With a random payload mass ``m`` per
sample, ``w = w_fixed + m w_per_kg`` and so ``d(s, p) = d_fixed(p) + m_s d_per_kg(p)``.

The deflection acts on the loaded (geometrically perturbed) tool: its point moves by
``d_pos`` and the error rotations compose, the geometric then the elastic, so the total
error is ``dp = dp_geo + dp_el`` and ``dR = dR_geo dR_el``: ``r = log(exp(r_geo)
exp(r_el))``. The serial exact model with a deterministic load gets it exactly, for free:
its errors are taken against the shifted reference ``(exp(-r_el) R0, p0 - dp_el)``
(:meth:`Elastic.exact_reference`). Elsewhere (parallel mechanisms, a random payload, the
first-order model) the Baker–Campbell–Hausdorff series to second order,
``r_geo + r_el + r_geo x r_el / 2``: its remainder (below ``|r|^3 / 12``, 1e-13 rad for
1e-4 rad errors) is far below the linear elastic model's own error (second order: the
compliance and the loads themselves move with the geometric error).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

EL_COLUMNS = ["dx_el_mm", "dy_el_mm", "dz_el_mm", "dpos_el_mm", "rx_el_rad", "ry_el_rad",
              "rz_el_rad", "drot_el_rad"]
STATS = ("mean", "std", "min", "max", "p50", "p95", "p99")


@dataclass
class Elastic:
    """What a run with loads and compliance adds to every sample-pose.

    d_fixed: (P, 6) deflection of the loads that do not scale with a random payload mass
    (with a deterministic payload: all of it); d_per_kg: (P, 6) deflection per kg of a
    random payload, or None; mass_param: the column of the payload mass in the sampled
    parameters (random payload), or None; mass: the payload's nominal (mean) mass, kg.
    """

    d_fixed: np.ndarray
    d_per_kg: np.ndarray | None = None
    mass_param: int | None = None
    mass: float = 0.0
    mass_region: tuple[float, float] = (0.0, 0.0)   # the random mass's tolerance band

    @property
    def random(self) -> bool:
        return self.mass_param is not None

    @property
    def d_nominal(self) -> np.ndarray:
        """(P, 6) the deflection at the nominal (mean) payload mass."""
        if self.d_per_kg is None:
            return self.d_fixed
        return self.d_fixed + self.mass * self.d_per_kg

    def operands(self, x: np.ndarray | None, groups) -> tuple:
        """The operands of :func:`compose_rows` after the rows: ``(d0, dk, mass,
        groups)`` for sampled parameters ``x`` (S, n_params), composing the error groups
        starting at the columns ``groups``."""
        if self.random:
            mass = np.ascontiguousarray(x[:, self.mass_param])
            dk = self.d_per_kg
        else:
            mass, dk = np.zeros(0), np.zeros((0, 6))
        return (np.ascontiguousarray(self.d_fixed if self.random else self.d_nominal),
                np.ascontiguousarray(dk), mass, np.asarray(groups, np.int64))

    def exact_reference(self, prop) -> tuple:
        """The serial exact model's reference with a deterministic deflection composed:
        ``(nom, R0', p0')`` with ``R0' = exp(-r_el) R0`` and ``p0' = p0 - dp_el``, the
        per-pose tables of :func:`~screwerr.propagation.serial_kernels.nominal_tiles`
        beside them: errors against it are ``dp_geo + dp_el`` and ``log(dR_geo dR_el)``
        exactly (built once per propagator)."""
        cache = getattr(self, "_exact", None)
        if cache is None or cache[0] is not prop:
            from screwerr.maths import lie
            from screwerr.propagation import serial_kernels

            d = self.d_nominal
            R0 = np.ascontiguousarray(lie.exp_so3(-d[:, 3:]) @ prop.R0)
            p0 = np.ascontiguousarray(prop.p0 - d[:, :3])
            cache = (prop, serial_kernels.nominal_tiles(*prop._trig, R0, p0), R0, p0)
            self._exact = cache
        return cache[1:]

    def linear_matrix(self, B: np.ndarray) -> np.ndarray:
        """:func:`linear_operands` of the first-order matrix ``B`` (made once per matrix)."""
        cache = getattr(self, "_linear", None)
        if cache is None or cache[0] is not B:
            cache = (B, linear_operands(self, B))
            self._linear = cache
        return cache[1]

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state.pop("_exact", None)          # rebuilt where needed (a worker process)
        state.pop("_linear", None)
        return state

    def constant_columns(self) -> dict[str, np.ndarray]:
        """The elastic columns of a deterministic load, (P,) each."""
        return deflection_columns(self.d_nominal)

    def constant_stats(self) -> dict[str, np.ndarray]:
        """``<col>_<stat>`` of the constant elastic columns: every statistic is the value,
        the standard deviation 0."""
        out = {}
        for c, v in self.constant_columns().items():
            for st in STATS:
                out[f"{c}_{st}"] = np.zeros_like(v) if st == "std" else v.copy()
        return out


def deflection_columns(d: np.ndarray) -> dict[str, np.ndarray]:
    """Deflections (..., 6) -> the eight elastic columns (...,) (with the norms)."""
    d = np.asarray(d, float)
    return {"dx_el_mm": d[..., 0], "dy_el_mm": d[..., 1], "dz_el_mm": d[..., 2],
            "dpos_el_mm": np.linalg.norm(d[..., :3], axis=-1),
            "rx_el_rad": d[..., 3], "ry_el_rad": d[..., 4], "rz_el_rad": d[..., 5],
            "drot_el_rad": np.linalg.norm(d[..., 3:], axis=-1)}


def compose(geo: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Total error of geometric errors geo (..., 8) (dx, dy, dz, dpos, rx, ry, rz, drot)
    and deflections d (..., 6), numpy (the compiled kernel's oracle)."""
    dp = geo[..., 0:3] + d[..., 0:3]
    rg, re = geo[..., 4:7], d[..., 3:6]
    r = re + rg + 0.5 * np.cross(rg, re)
    return np.concatenate([dp, np.linalg.norm(dp, axis=-1, keepdims=True), r,
                           np.linalg.norm(r, axis=-1, keepdims=True)], axis=-1)


@njit(cache=True, nogil=True)
def compose_rows(vals, i0, i1, d0, dk, mass, groups):  # pragma: no cover
    """Rows ``i0:i1`` of vals (S, P, C): each 8-column error group starting at a column
    of ``groups`` becomes the total with the deflection ``d0[p] + mass[s] dk[p]``
    (``dk`` empty: ``d0`` alone)."""
    for g in groups:
        if dk.shape[0] == 0:
            _compose_fixed(vals, i0, i1, d0, g)
        else:
            _compose_random(vals, i0, i1, d0, dk, mass, g)


@njit(cache=True, nogil=True, inline="always")
def _put(vals, s, p, c, x, y, z, rx, ry, rz):  # pragma: no cover
    """Eight error columns from column c: the components and their two norms."""
    vals[s, p, c] = x
    vals[s, p, c + 1] = y
    vals[s, p, c + 2] = z
    vals[s, p, c + 3] = np.sqrt(x * x + y * y + z * z)
    vals[s, p, c + 4] = rx
    vals[s, p, c + 5] = ry
    vals[s, p, c + 6] = rz
    vals[s, p, c + 7] = np.sqrt(rx * rx + ry * ry + rz * rz)


@njit(cache=True, nogil=True, inline="always")
def _total(vals, s, p, g, ex, ey, ez, ax, ay, az):  # pragma: no cover
    bx = vals[s, p, g + 4]
    by = vals[s, p, g + 5]
    bz = vals[s, p, g + 6]
    _put(vals, s, p, g, vals[s, p, g] + ex, vals[s, p, g + 1] + ey,
         vals[s, p, g + 2] + ez, ax + bx + 0.5 * (by * az - bz * ay),
         ay + by + 0.5 * (bz * ax - bx * az), az + bz + 0.5 * (bx * ay - by * ax))


@njit(cache=True, nogil=True)
def _compose_fixed(vals, i0, i1, d0, g):  # pragma: no cover
    for s in range(i0, i1):
        for p in range(vals.shape[1]):
            _total(vals, s, p, g, d0[p, 0], d0[p, 1], d0[p, 2], d0[p, 3], d0[p, 4],
                   d0[p, 5])


@njit(cache=True, nogil=True)
def _compose_random(vals, i0, i1, d0, dk, mass, g):  # pragma: no cover
    for s in range(i0, i1):
        m = mass[s]
        for p in range(vals.shape[1]):
            _total(vals, s, p, g, d0[p, 0] + m * dk[p, 0], d0[p, 1] + m * dk[p, 1],
                   d0[p, 2] + m * dk[p, 2], d0[p, 3] + m * dk[p, 3],
                   d0[p, 4] + m * dk[p, 4], d0[p, 5] + m * dk[p, 5])


def linear_operands(el: Elastic, B: np.ndarray) -> np.ndarray:
    """The first-order model's matrix ``B`` (r, P * 6) with the composition of a
    deterministic deflection folded in: the rotation rows of pose p times
    ``(I - [r_el]x / 2)^T``, so that ``delta @ B'`` plus the deflection (added in
    :func:`linear_finish_offset`) is :func:`compose` of the first-order error, which is
    linear in it: ``r = r_el + (I - [r_el]x / 2) r_geo``, ``dp = dp_geo + dp_el``."""
    P = el.d_nominal.shape[0]
    r = el.d_nominal[:, 3:]
    K = np.zeros((P, 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -r[:, 2], r[:, 1], -r[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = r[:, 2], -r[:, 1], r[:, 0]
    M = np.eye(3)[None] - 0.5 * K                              # (P, 3, 3)
    Bp = B.reshape(B.shape[0], P, 6).copy()
    Bp[:, :, 3:] = np.einsum("rpj,pij->rpi", B.reshape(B.shape[0], P, 6)[:, :, 3:], M)
    return np.ascontiguousarray(Bp.reshape(B.shape))


@njit(cache=True, nogil=True, inline="always")
def linear_finish_offset(G, out, d):  # pragma: no cover
    """First-order components G (S, P, 6) plus the deflection d (P, 6) -> out (S, P, 8)
    (:func:`screwerr.propagation.serial_kernels.linear_finish` with the offset)."""
    for s in range(G.shape[0]):
        for p in range(G.shape[1]):
            _put(out, s, p, 0, G[s, p, 0] + d[p, 0], G[s, p, 1] + d[p, 1],
                 G[s, p, 2] + d[p, 2], G[s, p, 3] + d[p, 3], G[s, p, 4] + d[p, 4],
                 G[s, p, 5] + d[p, 5])
