"""Variance contributions against Monte Carlo, one source at a time."""

from __future__ import annotations

import numpy as np

from screwerr.products.contributions import (OUTPUTS, contributions, long_table, ranking,
                                    ranking_by_source, shares)
from screwerr.sampling.distributions import Dist
from screwerr.propagation.serial import SerialPropagator

from test_serial import ALL, Q, delta_of, entry, puma_dh, sample, sources_for

ENTRIES = [
    entry("dh", ALL, params={"a": Dist.from_band(-0.05, 0.05), "alpha": Dist.from_band(
        -2e-4, 2e-4, "uniform"), "d": Dist.from_band(-0.08, 0.02, "triangular")}),
    entry("clearance", ["j2", "j3"], hole_dist=Dist.from_band(0, 0.025, "truncnormal"),
          shaft_dist=Dist.from_band(-0.025, -0.009, "truncnormal")),
    entry("actuation", ALL, values={j: Dist.from_band(-1e-4, 2e-4, "truncnormal")
                                    for j in ALL}),
]


def test_one_at_a_time_monte_carlo_matches_the_contributions():
    chain = puma_dh()
    srcs = sources_for(chain, ENTRIES)
    prop = SerialPropagator(chain, srcs, Q)
    c = contributions(prop.jacobian, srcs)
    labels = [g[0] for g in c["groups"]]
    d_all = delta_of(srcs, sample(srcs, 60000, seed=11))
    col = 0
    for src in srcs:
        n = len(src.screws)
        d = np.zeros_like(d_all)
        d[:, col:col + n] = d_all[:, col:col + n]
        col += n
        lin = prop.linear(d)
        mine = [k for k, lab in enumerate(labels) if lab == src.label]
        for o, name in enumerate(OUTPUTS[:6]):
            k = [0, 1, 2, 4, 5, 6][o]
            expect = c["value"][:, o, mine].sum(axis=1)
            np.testing.assert_allclose(lin[..., k].var(axis=0), expect, rtol=0.05,
                                       atol=1e-6 * expect.max())
    # the mean squares of the norms, bias included (asymmetric bands)
    lin = prop.linear(d_all)
    np.testing.assert_allclose((lin[..., 3] ** 2).mean(axis=0), c["value"][:, 6].sum(-1),
                               rtol=0.03)
    np.testing.assert_allclose((lin[..., 7] ** 2).mean(axis=0), c["value"][:, 7].sum(-1),
                               rtol=0.03)
    assert (c["value"][:, 6, -1] > 0).all()            # a real systematic part here


def test_shares_table_and_ranking():
    chain = puma_dh()
    srcs = sources_for(chain, ENTRIES)
    c = contributions(SerialPropagator(chain, srcs, Q).jacobian, srcs)
    np.testing.assert_allclose(shares(c["value"]).sum(-1), 1.0, rtol=1e-12)
    t = long_table(c)
    assert list(t.columns) == ["pose", "source", "parameter", "output", "share",
                               "contribution"]
    g = t.groupby(["pose", "output"])["share"].sum()
    np.testing.assert_allclose(g.to_numpy(), 1.0, rtol=1e-12)
    assert set(t["parameter"]) >= {"clearance.j2", "dh.j2.a_mm", "actuation.j6.q_rad",
                                   "mean offset"}
    r = ranking(c, "dpos_mm_ms")
    assert [x["share"] for x in r] == sorted((x["share"] for x in r), reverse=True)
    assert 0 < sum(x["share"] for x in ranking(c, "dpos_mm_ms", top=1000)) <= 1 + 1e-12


def test_source_ranking_sums_the_parameters():
    chain = puma_dh()
    srcs = sources_for(chain, ENTRIES)
    c = contributions(SerialPropagator(chain, srcs, Q).jacobian, srcs)
    by = ranking_by_source(c, "dpos_mm_ms")
    assert abs(sum(x["share"] for x in by) - 1.0) < 1e-12
    per = {x["parameter"]: x["share"] for x in ranking(c, "dpos_mm_ms", top=10**6)}
    dh = sum(v for k, v in per.items() if k.startswith("dh."))
    assert [x for x in by if x["source"] == "dh[0]"][0]["share"] == __import__(
        "pytest").approx(dh, rel=1e-12)
