"""The statistics of the elastic columns under a random payload, from the payload mass
alone (MODEL.md 6).

Per sample s and pose p the deflection is ``d(s, p) = a_p + m_s b_p`` (``a`` the
deflection of the loads that do not scale with the mass, ``b`` the deflection per kg):
affine in one scalar. So the statistics of its components follow from those of the
sampled masses, and the norms ``|a_p + m b_p|`` (convex in m) from their distribution,
without scanning eight more columns per sample-pose:

- components: mean ``a + b mean(m)``, std ``|b| std(m)``, min/max and quantiles ``a + b``
  times the mass's (its ``1 - q`` quantile where ``b < 0``; numpy's linear quantiles are
  symmetric so);
- norms: mean, min and max summed and compared over every sample-pose in a compiled pass
  per block (deterministic: folded in block order), the mean square exactly from the
  mass's moments; quantiles by the count of masses ``m`` with ``|a + m b| <= v`` (an
  interval of m): from every sampled mass while they are few (exact, numpy's linear
  method per pose, as the other columns), else from the mass's streaming histogram
  (65536 bins) by bisection on ``v``.

The statistics cover every sample (a deflection does not depend on whether the
perturbed kinematics converged).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from screwerr.products.base import Product
from screwerr.propagation.elastic import EL_COLUMNS

_COMP = {"dx_el_mm": 0, "dy_el_mm": 1, "dz_el_mm": 2, "rx_el_rad": 3, "ry_el_rad": 4,
         "rz_el_rad": 5}
_NORM = {"dpos_el_mm": slice(0, 3), "drot_el_rad": slice(3, 6)}
QUANTILES = {"p50": 0.5, "p95": 0.95, "p99": 0.99}
N_BINS = 65536


@njit(cache=True, nogil=True)
def _norm_block(m, a, b, out):  # pragma: no cover
    """Per pose the sum, min and max over the block's masses m (n,) of |a_p + m b_p|
    for the position (a, b columns 0..2: out rows 0..2) and rotation (3..5: rows 3..5)
    parts: out (6, P)."""
    for p in range(a.shape[0]):
        for k in (0, 3):
            sm = 0.0
            lo = np.inf
            hi = -np.inf
            for s in range(m.shape[0]):
                x = a[p, k] + m[s] * b[p, k]
                y = a[p, k + 1] + m[s] * b[p, k + 1]
                z = a[p, k + 2] + m[s] * b[p, k + 2]
                g = np.sqrt(x * x + y * y + z * z)
                sm += g
                lo = min(lo, g)
                hi = max(hi, g)
            out[k, p] = sm
            out[k + 1, p] = lo
            out[k + 2, p] = hi


class ElasticStats(Product):
    """The elastic columns' statistics of a random payload (see the module docstring);
    their per-sample values are written by the cloud product."""

    name = "elastic_stats"

    @classmethod
    def applies(cls, plan) -> bool:
        el = getattr(plan, "elastic", None)
        return el is not None and el.random

    def __init__(self, plan) -> None:
        super().__init__(plan)
        from screwerr.statistics.streaming import PoseStats

        el = plan.elastic
        self.a = np.ascontiguousarray(el.d_fixed)
        self.b = np.ascontiguousarray(el.d_per_kg)
        P = self.a.shape[0]
        self.mass = PoseStats(1, ["mass_kg"], n_samples_total=plan.samples,
                              n_bins=N_BINS)
        self.masses: list[np.ndarray] | None = [] if self.mass.exact else None
        self.sums = np.zeros((2, P))
        self.low = np.full((2, P), np.inf)
        self.high = np.full((2, P), -np.inf)

    def block(self, b, start, stop, x, vals):
        m = np.ascontiguousarray(x[:, self.plan.elastic.mass_param])
        part = np.empty((6, self.a.shape[0]))
        _norm_block(m, self.a, self.b, part)
        return m.copy(), part

    def fold(self, part) -> None:
        m, nb = part
        self.mass.update(m.reshape(-1, 1, 1))
        if self.masses is not None:
            self.masses.append(m)
        self.sums += nb[[0, 3]]
        self.low = np.minimum(self.low, nb[[1, 4]])
        self.high = np.maximum(self.high, nb[[2, 5]])

    def statistics(self, samples: int) -> dict[str, np.ndarray]:
        """``<column>_<stat>`` (P,) for the eight elastic columns."""
        r = self.mass.result()
        mean, std = r["mass_kg_mean"][0], r["mass_kg_std"][0]
        mn, mx = r["mass_kg_min"][0], r["mass_kg_max"][0]
        levels = np.array(list(QUANTILES.values()))
        qm = self.mass.quantiles(np.concatenate([levels, 1.0 - levels]))["mass_kg"][:, 0]
        q_up, q_down = qm[:len(levels)], qm[len(levels):]
        a, b = self.a, self.b
        out: dict[str, np.ndarray] = {}
        for c, k in _COMP.items():
            ak, bk = a[:, k], b[:, k]
            up = bk >= 0
            out[f"{c}_mean"] = ak + bk * mean
            out[f"{c}_std"] = np.abs(bk) * std
            out[f"{c}_min"] = ak + bk * np.where(up, mn, mx)
            out[f"{c}_max"] = ak + bk * np.where(up, mx, mn)
            for (name, _q), qu, qd in zip(QUANTILES.items(), q_up, q_down):
                out[f"{c}_{name}"] = ak + bk * np.where(up, qu, qd)
        n = float(samples)
        m2 = std ** 2 * (n - 1.0) / n + mean ** 2 if n > 1 else mean ** 2     # E[m^2]
        for j, (c, sl) in enumerate(_NORM.items()):
            A = np.einsum("pi,pi->p", a[:, sl], a[:, sl])
            B = np.einsum("pi,pi->p", a[:, sl], b[:, sl])
            C = np.einsum("pi,pi->p", b[:, sl], b[:, sl])
            mu = self.sums[j] / n
            ms = A + 2.0 * B * mean + C * m2                # E|a + m b|^2, exactly
            out[f"{c}_mean"] = mu
            out[f"{c}_std"] = np.sqrt(np.maximum(ms - mu * mu, 0.0) * n / max(n - 1.0, 1.0))
            out[f"{c}_min"] = self.low[j].copy()
            out[f"{c}_max"] = self.high[j].copy()
            qv = self._norm_quantiles(a[:, sl], b[:, sl], levels, A, B, C, j)
            for k, name in enumerate(QUANTILES):
                out[f"{c}_{name}"] = np.clip(qv[k], self.low[j], self.high[j])
        return out

    def _norm_quantiles(self, a, b, levels, A, B, C, j) -> np.ndarray:
        """Quantiles (Q, P) of |a_p + m b_p| over the sampled masses."""
        P = a.shape[0]
        if self.masses is not None:                    # every mass kept: exact
            m = np.concatenate(self.masses)
            out = np.empty((len(levels), P))
            step = max(1, 4_000_000 // max(len(m), 1))
            for p0 in range(0, P, step):               # pose chunks: bounded memory
                sl = slice(p0, min(P, p0 + step))
                g = np.linalg.norm(a[None, sl] + m[:, None, None] * b[None, sl], axis=-1)
                out[:, sl] = np.quantile(g, levels, axis=0)
            return out
        # the mass's distribution from its histogram: F(x) by interpolating a dense
        # quantile grid, then v with F(r2(v)) - F(r1(v)) = q by bisection
        grid = np.linspace(0.0, 1.0, 4097)
        qm = self.mass.quantiles(grid)["mass_kg"][:, 0]

        def cdf(x):
            return np.interp(x, qm, grid, left=0.0, right=1.0)

        lo, hi = self.low[j].copy(), self.high[j].copy()
        out = np.empty((len(levels), P))
        Cs = np.where(C > 0, C, 1.0)
        for k, q in enumerate(levels):
            a_, b_ = lo.copy(), hi.copy()
            for _ in range(60):
                v = 0.5 * (a_ + b_)
                disc = np.maximum(B * B - C * (A - v * v), 0.0)
                r1, r2 = (-B - np.sqrt(disc)) / Cs, (-B + np.sqrt(disc)) / Cs
                frac = np.where(C > 0, cdf(r2) - cdf(r1), 1.0)
                below = frac < q
                a_ = np.where(below, v, a_)
                b_ = np.where(below, b_, v)
            out[k] = 0.5 * (a_ + b_)
        return out


def elastic_columns(el, m: np.ndarray) -> dict[str, np.ndarray]:
    """The eight elastic columns of samples with masses m (S,): ``{column: (S, P)}``."""
    from screwerr.propagation.elastic import deflection_columns

    d = el.d_fixed[None] + m[:, None, None] * el.d_per_kg[None]
    cols = deflection_columns(d)
    return {c: cols[c] for c in EL_COLUMNS}
