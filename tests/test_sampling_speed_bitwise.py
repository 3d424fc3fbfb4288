"""The compiled sampling and ball-clearance screw map give bit for bit what the numpy
expressions they replaced give: numpy's PCG64 stream, the inverse CDFs column by column
(scalar AS 241), the ball centre offsets."""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest

from screwerr.model.sources.limbs import BallClearanceSource
from screwerr.sampling import blocks as sampling
from screwerr.sampling.distributions import Dist

TINY = 2.0**-54

DISTS = [Dist.normal(0.1, 0.02), Dist.from_band(-0.05, 0.05, "uniform"),
         Dist.from_band(0.0, 0.025, "truncnormal"), Dist.fixed(0.3),
         Dist.from_band(-0.05, 0.05, "triangular"), Dist.normal(0.0, 1e-3),
         Dist.from_band(-1e-6, 1e-6, "truncnormal", sigma=1e-9),
         Dist.from_band(-0.01, 0.03, "truncnormal")]


@pytest.mark.parametrize("seed,block", [(0, 0), (1, 3), (11, 1000), (2**40 + 3, 2**40 + 5)])
def test_compiled_pcg64_is_numpys_stream(seed, block):
    for size in list(range(10)) + [1021, 4096]:
        ref = np.clip(sampling._block_rng(seed, block).random(size), TINY, 1.0 - TINY)
        got = np.empty(size)
        sampling._pcg64_clipped(sampling._block_state(seed, block), got)
        assert got.tobytes() == ref.tobytes()


@numba.njit
def _ppf_by_column(u, kinds, prm, out):
    """The column-by-column inverse CDFs with the scalar quantile (the reference)."""
    n, d = u.shape
    for j in range(d):
        k = kinds[j]
        a = prm[j, 0]; b = prm[j, 1]; c = prm[j, 2]; e = prm[j, 3]
        lo = prm[j, 4]; hi = prm[j, 5]
        for i in range(n):
            x = u[i, j]
            if k == 1:
                v = a + b * sampling._ndtri(x)
            elif k == 4:
                v = min(max(a + b * sampling._ndtri(c + x * (e - c)), lo), hi)
            elif k == 0:
                v = a
            elif k == 2:
                v = lo + (hi - lo) * x
            else:
                h = 0.5 * (hi - lo)
                if x < 0.5:
                    v = a - h + h * math.sqrt(2.0 * x)
                else:
                    v = a + h - h * math.sqrt(2.0 * (1.0 - x))
            out[i, j] = v


@pytest.mark.parametrize("n", [1, 3, 63, 64, 65, 700, 5000])
def test_tiled_inverse_cdfs_are_the_column_by_column_ones(n):
    rng = np.random.default_rng(n)
    table = sampling.ParamTable([DISTS[i % len(DISTS)] for i in range(13)])
    u = rng.random((n, 13))
    edge = [TINY, 1.0 - 2.0**-53, 1e-300, 0.075, 0.925, 0.5, 0.5 + 0.425, 0.5 - 0.425]
    u[: min(n, len(edge))] = np.array(edge)[: min(n, len(edge)), None]
    ref = np.empty_like(u)
    _ppf_by_column(u, table.kinds, table.prm, ref)
    assert table.ppf(u).tobytes() == ref.tobytes()


@pytest.mark.parametrize("n", [1, 3, 64, 65, 1024])
def test_random_draw_is_the_generators_uniforms_through_the_table(n):
    none = sampling.GaussianCopula([])
    for d in (1, 5, 13):
        table = sampling.ParamTable([DISTS[i % len(DISTS)] for i in range(d)])
        for seed, b in ((7, 0), (7, 4), (123, 2**33)):
            u = np.clip(sampling._block_rng(seed, b).random((n, d)), TINY, 1.0 - TINY)
            ref = np.empty_like(u)
            _ppf_by_column(u, table.kinds, table.prm, ref)
            assert sampling.draw(seed, "random", b, n, table, none).tobytes() == ref.tobytes()


def _ball_numpy(src, x):
    """The numpy expressions of the ball-clearance screw map before it was compiled."""
    k = src._per()
    z, phi = x[:, 0::k], x[:, 1::k]
    r = src.radii[None, :] * (np.ones_like(z) if src.contact else np.cbrt(x[:, 2::k]))
    rho = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    out = np.empty((x.shape[0], 3 * z.shape[1]))
    out[:, 0::3] = r * rho * np.cos(phi)
    out[:, 1::3] = r * rho * np.sin(phi)
    out[:, 2::3] = r * z
    return out


@pytest.mark.parametrize("contact", [True, False])
@pytest.mark.parametrize("balls", [1, 6, 12])
def test_ball_offsets_are_the_numpy_ones(contact, balls):
    rng = np.random.default_rng(balls + 10 * contact)
    src = BallClearanceSource("ball-clearance", 0, "balls")
    src.contact = contact
    src.radii = rng.random(balls) * 0.02
    k = 2 if contact else 3
    S = 3000
    x = np.empty((S, k * balls))
    x[:, 0::k] = rng.uniform(-1.0, 1.0, (S, balls))
    x[:, 1::k] = rng.uniform(0.0, 2.0 * np.pi, (S, balls))
    if not contact:
        x[:, 2::k] = rng.random((S, balls))
    x[:3, 0] = [1.0, -1.0, 1.0 + 2.0**-52]
    ref = _ball_numpy(src, x)
    assert src.screw_coords(x).tobytes() == ref.tobytes()
    # columns of a wider parameter block into columns of a wider delta, as ScrewMap does
    wide = np.concatenate([rng.random((S, 3)), x, rng.random((S, 2))], axis=1)
    out = np.zeros((S, 3 * balls + 5))
    src.screw_coords(wide[:, 3:3 + k * balls], out=out[:, 2:2 + 3 * balls])
    assert np.ascontiguousarray(out[:, 2:2 + 3 * balls]).tobytes() == ref.tobytes()
