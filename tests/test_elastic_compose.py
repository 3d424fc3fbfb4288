"""The elastic deflection composed with the geometric error: the compiled kernel against
its numpy oracle, and against the exact composition of the two displacements."""

import numpy as np
from hypothesis import given, settings, strategies as st

from screwerr.maths import lie
from screwerr.propagation.elastic import EL_COLUMNS, Elastic, compose, compose_rows
from screwerr.propagation.serial import error_columns


def _geo(rng, S, P, scale):
    T0 = lie.exp_se3(rng.normal(size=(P, 6)))
    d = scale * rng.normal(size=(S, P, 6))
    T = lie.exp_se3(d) @ T0[None]
    return error_columns(T, np.broadcast_to(T0, T.shape)), T, T0


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from([1e-6, 1e-4, 1e-2]),
       st.booleans(), st.booleans())
def test_kernel_matches_numpy(seed, scale, random, both):
    rng = np.random.default_rng(seed)
    S, P = 5, 4
    geo, _, _ = _geo(rng, S, P, scale)
    d0 = scale * rng.normal(size=(P, 6))
    dk = scale * rng.normal(size=(P, 6))
    mass = 5 + rng.normal(size=S)
    groups = [0, 8] if both else [0]
    vals = np.zeros((S, P, 8 * len(groups)))
    for g in groups:
        vals[:, :, g:g + 8] = geo
    el = Elastic(d0, dk if random else None, 0 if random else None, 5.0)
    x = mass[:, None]
    ops = el.operands(x, groups)
    compose_rows(vals, 0, S, *ops)
    d = d0[None] + (mass[:, None, None] * dk[None] if random else 0.0)
    d = np.broadcast_to(d, (S, P, 6))
    want = compose(geo, d)
    for g in groups:
        np.testing.assert_allclose(vals[:, :, g:g + 8], want, rtol=1e-14, atol=1e-300)
    if random:              # the per-sample elastic columns of the cloud
        from screwerr.products.elastic_stats import elastic_columns

        el_cols = np.stack(list(elastic_columns(el, mass).values()), axis=-1)
        np.testing.assert_allclose(el_cols[..., [0, 1, 2, 4, 5, 6]], d, rtol=1e-15)
        np.testing.assert_allclose(el_cols[..., 3], np.linalg.norm(d[..., :3], axis=-1),
                                   rtol=1e-14)
    assert len(EL_COLUMNS) == 8


def test_composition_is_the_displacement_after_the_geometric_error():
    """compose() equals the tool point moved by d[:3] after the geometric error and the
    error rotations composed, dR = dR_geo dR_el, to third order in the rotations (the
    BCH remainder)."""
    rng = np.random.default_rng(3)
    for scale in (1e-6, 1e-4, 1e-3):
        geo, T, T0 = _geo(rng, 50, 3, scale)
        d = scale * rng.normal(size=(50, 3, 6))
        R0 = np.broadcast_to(T0[..., :3, :3], T[..., :3, :3].shape)
        R = T[..., :3, :3] @ np.swapaxes(R0, -1, -2) @ lie.exp_so3(d[..., 3:]) @ R0
        p = T[..., :3, 3] + d[..., :3]
        Tt = np.broadcast_to(np.eye(4), T.shape).copy()
        Tt[..., :3, :3], Tt[..., :3, 3] = R, p
        want = error_columns(Tt, np.broadcast_to(T0, T.shape))
        got = compose(geo, d)
        # positions of order 1 mm: their rounding, 1e-16 mm, is the tolerance
        np.testing.assert_allclose(got[..., :4], want[..., :4], rtol=1e-9, atol=1e-14)
        err = np.abs(got[..., 4:] - want[..., 4:]).max()
        assert err <= 0.5 * (3 * scale) ** 3 + 1e-15, (scale, err)    # + rounding
