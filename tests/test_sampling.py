"""Sampling blocks and distributions, against scipy.stats."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats
from scipy.stats import qmc

from screwerr.sampling import blocks as sampling
from screwerr.sampling.distributions import Dist

U = (np.arange(1, 200) - 0.5) / 199


@pytest.mark.parametrize("dist,ref", [
    (Dist.normal(0.1, 0.02), stats.norm(0.1, 0.02)),
    (Dist.from_band(-0.05, 0.02), stats.norm(-0.015, 0.07 / 6)),
    (Dist.from_band(-0.05, 0.05, "uniform"), stats.uniform(-0.05, 0.1)),
    (Dist.from_band(-0.05, 0.05, "triangular"), stats.triang(0.5, -0.05, 0.1)),
    (Dist.from_band(0.0, 0.025, "truncnormal"),
     stats.truncnorm(-3, 3, loc=0.0125, scale=0.025 / 6)),
])
def test_inverse_cdf_matches_scipy(dist, ref):
    np.testing.assert_allclose(dist.ppf(U), ref.ppf(U), rtol=1e-10, atol=1e-14)
    assert dist.variance() == pytest.approx(ref.var(), rel=1e-9)


def test_fixed_and_regions():
    d = Dist.fixed(-0.2)
    np.testing.assert_array_equal(d.ppf(U), -0.2)
    assert d.region() == (-0.2, -0.2) and d.variance() == 0 and not d.is_random
    assert Dist.normal(0, 1).region() == (-3, 3)
    assert Dist.from_band(-0.05, 0.02, "uniform").region() == (-0.05, 0.02)


def test_blocks_do_not_depend_on_how_many_are_drawn():
    a = sampling.uniforms(7, "random", 3, 1024, 5)
    b = sampling.uniforms(7, "random", 3, 1024, 5)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sampling.uniforms(7, "random", 4, 1024, 5))
    assert not np.array_equal(a, sampling.uniforms(8, "random", 3, 1024, 5))
    assert a.min() > 0 and a.max() < 1


def test_sobol_blocks_are_slices_of_one_sequence():
    whole = qmc.Sobol(4, scramble=True, seed=np.random.default_rng(3)).random(4096)
    parts = np.concatenate([sampling.uniforms(3, "sobol", b, 1024, 4) for b in range(4)])
    np.testing.assert_allclose(parts, np.clip(whole, 2.0**-54, 1 - 2.0**-54), rtol=0)


def test_lhs_stratifies_each_block():
    u = sampling.uniforms(1, "lhs", 0, 1024, 6)
    strata = np.floor(u * 1024).astype(int)
    for j in range(6):
        assert sorted(strata[:, j]) == list(range(1024))


def test_block_ranges():
    assert sampling.block_ranges(2500, 1024) == [(0, 1024), (1024, 2048), (2048, 2500)]
    assert sampling.block_ranges(1, 1024) == [(0, 1)]


def test_compiled_inverse_cdfs_match_the_reference():
    from scipy import special

    u = np.concatenate([np.random.default_rng(0).random(200_000),
                        [2.0**-54, 1e-20, 0.075, 0.5, 0.925, 1 - 2.0**-53]])
    z = sampling.ParamTable([Dist.normal(0.0, 1.0)]).ppf(u[:, None])[:, 0]
    np.testing.assert_allclose(z, special.ndtri(u), rtol=4e-15, atol=0)
    dists = [Dist.normal(0.1, 0.02), Dist.from_band(-0.05, 0.02),
             Dist.from_band(-0.05, 0.05, "uniform"), Dist.from_band(-0.05, 0.05, "triangular"),
             Dist.from_band(0.0, 0.025, "truncnormal"), Dist.fixed(0.3),
             Dist.from_band(-1e-6, 1e-6, "truncnormal", sigma=1e-9)]
    U = np.random.default_rng(1).random((4096, len(dists)))
    np.testing.assert_allclose(sampling.ParamTable(dists).ppf(U),
                               sampling.sample_params(dists, U), rtol=1e-13, atol=1e-16 * 0.1)


def test_vectorised_normal_quantile_is_bitwise_the_scalar_one():
    """The two-pass ndtri (central branch vectorised, tails one by one) gives bit for bit
    what AS 241 gives value by value, on both sides of the 0.425 branch point."""
    from screwerr.sampling.blocks import _ndtri, _ndtri_into
    import numba

    @numba.njit
    def scalar(p, out):
        for i in range(p.shape[0]):
            out[i] = _ndtri(p[i])

    rng = np.random.default_rng(3)
    p = np.concatenate([rng.random(50_000), 0.5 + rng.uniform(-1, 1, 2000) * 1e-12 + 0.425,
                        0.5 - 0.425 + rng.uniform(-1, 1, 2000) * 1e-12,
                        [0.075, 0.925, 0.5, 2.0**-54, 1 - 2.0**-53, 1e-300]])
    a, b = np.empty_like(p), np.empty_like(p)
    scalar(p, a)
    _ndtri_into(p, b, np.empty(p.size, np.int64))
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("method", ["random", "lhs", "sobol"])
def test_draw_is_the_inverse_cdf_of_the_block_uniforms(method):
    """The one-call draw (random: numba's binding of the same PCG64 stream) is bit for
    bit the uniforms of the block through the compiled inverse CDFs."""
    dists = [Dist.normal(0.1, 0.02), Dist.from_band(-0.05, 0.05, "uniform"),
             Dist.from_band(0.0, 0.025, "truncnormal"), Dist.fixed(0.3),
             Dist.from_band(-0.05, 0.05, "triangular")]
    table = sampling.ParamTable(dists)
    none = sampling.GaussianCopula([])
    for b in (0, 3):
        ref = table.ppf(sampling.uniforms(11, method, b, 700, len(dists), block=1024))
        got = sampling.draw(11, method, b, 700, table, none, block=1024)
        assert got.tobytes() == ref.tobytes()
    corr = sampling.GaussianCopula([([0, 2], np.array([[1.0, 0.6], [0.6, 1.0]]))])
    ref = table.ppf(corr.apply(sampling.uniforms(11, method, 1, 700, len(dists))))
    assert sampling.draw(11, method, 1, 700, table, corr).tobytes() == ref.tobytes()
