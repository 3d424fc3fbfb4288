"""Distributions of scalar error parameters, in library units (mm, rad).

Every distribution is sampled by its inverse CDF from uniform variates in (0, 1), so the
same code serves plain random, Latin hypercube and scrambled Sobol sampling.

Each distribution also carries its *tolerance region* ``[low, high]`` (MODEL.md section 5):
the band of a ``±x`` or ``+a/-b`` tolerance, ``mean ± 3 sigma`` where only sigma is given,
and ``[value, value]`` for a fixed value.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

KINDS = ("normal", "truncnormal", "uniform", "triangular", "fixed")


@dataclass(frozen=True)
class Dist:
    """One scalar distribution.

    kind: normal | truncnormal | uniform | triangular | fixed.
    low, high: the tolerance region (band); for ``normal`` it is only used by worst-case
    analysis, the normal itself is not cut.  mean, sigma: of the (untruncated) normal.
    For ``triangular`` the mode is the band centre.  For ``fixed``, low == high == mean.
    """

    kind: str
    low: float
    high: float
    mean: float = 0.0
    sigma: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"unknown distribution {self.kind!r}; expected one of {KINDS}")
        if not (self.low <= self.high):
            raise ValueError(f"band low {self.low} above high {self.high}")

    # -- constructors ---------------------------------------------------------------
    @classmethod
    def from_band(cls, low: float, high: float, kind: str = "normal",
                  sigma: float | None = None) -> "Dist":
        """A tolerance band ``[low, high]``; normal/truncnormal default to band = ±3 sigma."""
        low, high = float(low), float(high)
        mean = 0.5 * (low + high)
        if kind == "fixed":
            raise ValueError("a fixed distribution takes a value, not a band")
        if sigma is None:
            sigma = (high - low) / 6.0
        return cls(kind, low, high, mean, float(sigma))

    @classmethod
    def normal(cls, mean: float, sigma: float) -> "Dist":
        return cls("normal", mean - 3.0 * sigma, mean + 3.0 * sigma, float(mean), float(sigma))

    @classmethod
    def fixed(cls, value: float) -> "Dist":
        value = float(value)
        return cls("fixed", value, value, value, 0.0)

    # -- properties -------------------------------------------------------------------
    @property
    def is_random(self) -> bool:
        return self.kind != "fixed" and (self.high > self.low or self.sigma > 0)

    def region(self) -> tuple[float, float]:
        """Tolerance region ``(low, high)`` used by worst-case analysis."""
        return self.low, self.high

    def expectation(self) -> float:
        """Mean of the distribution (the truncated law's for ``truncnormal``)."""
        if self.kind in ("fixed", "normal"):
            return self.mean
        if self.kind in ("uniform", "triangular"):
            return 0.5 * (self.low + self.high)
        if self.sigma == 0.0:
            return float(np.clip(self.mean, self.low, self.high))
        a = (self.low - self.mean) / self.sigma
        b = (self.high - self.mean) / self.sigma
        z = _special().ndtr(b) - _special().ndtr(a)
        return float(self.mean + self.sigma * (_phi(a) - _phi(b)) / z)

    def variance(self) -> float:
        """Variance of the distribution (for first-order contribution analysis)."""
        w = self.high - self.low
        if self.kind == "fixed":
            return 0.0
        if self.kind == "normal":
            return self.sigma**2
        if self.kind == "uniform":
            return w * w / 12.0
        if self.kind == "triangular":
            return w * w / 24.0
        # truncated normal
        if self.sigma == 0.0:
            return 0.0
        a = (self.low - self.mean) / self.sigma
        b = (self.high - self.mean) / self.sigma
        z = _special().ndtr(b) - _special().ndtr(a)
        pa, pb = _phi(a), _phi(b)
        m = (pa - pb) / z
        return float(self.sigma**2 * (1.0 + (a * pa - b * pb) / z - m * m))

    # -- sampling -----------------------------------------------------------------------
    def ppf(self, u: np.ndarray) -> np.ndarray:
        """Inverse CDF at uniform variates ``u`` in (0, 1); any shape, float64 out."""
        u = np.asarray(u, dtype=np.float64)
        if self.kind == "fixed":
            return np.full(u.shape, self.mean)
        if self.kind == "normal":
            return self.mean + self.sigma * _special().ndtri(u)
        if self.kind == "uniform":
            return self.low + (self.high - self.low) * u
        if self.kind == "triangular":
            # symmetric triangle on [low, high] with its mode at the centre
            c = 0.5 * (self.low + self.high)
            h = 0.5 * (self.high - self.low)
            return np.where(u < 0.5, c - h + h * np.sqrt(2.0 * u),
                            c + h - h * np.sqrt(2.0 * (1.0 - u)))
        # truncated normal by inverse CDF of the truncated law
        if self.sigma == 0.0:
            return np.full(u.shape, np.clip(self.mean, self.low, self.high))
        a = (self.low - self.mean) / self.sigma
        b = (self.high - self.mean) / self.sigma
        ca, cb = _special().ndtr(a), _special().ndtr(b)
        x = self.mean + self.sigma * _special().ndtri(ca + u * (cb - ca))
        return np.clip(x, self.low, self.high)


def _special():
    """scipy.special, imported at first use (it costs ~0.25 s at start-up)."""
    from scipy import special

    return special


def _phi(x: float) -> float:
    return float(np.exp(-0.5 * x * x) / np.sqrt(2.0 * np.pi))
