"""Random arms (hypothesis): canonical chain vs plain D–H, kernel vs numpy, J vs finite
differences, for any mix of R and P joints, conventions and sources."""

from __future__ import annotations

from types import SimpleNamespace as NS

import numpy as np
from hypothesis import given, settings, strategies as st

from screwerr.sampling.distributions import Dist
from screwerr.model.mechanisms import serial
from screwerr.propagation.serial import SerialPropagator
from screwerr.model.sources import build_sources

from arms import dh_forward

angle = st.floats(-np.pi, np.pi, allow_nan=False)
length = st.floats(-500, 500, allow_nan=False)
joint = st.tuples(angle, length, length, angle, st.sampled_from(["R", "R", "P"]),
                  st.floats(-0.05, 0.05))


def build(rows, modified):
    joints = [NS(name=f"j{i}", type=t, theta=th, d=d, a=a, alpha=al, beta=b)
              for i, (th, d, a, al, t, b) in enumerate(rows)]
    return serial.from_dh(joints, modified=modified), joints


def entries(joints):
    names = [j.name for j in joints]
    rev = [j.name for j in joints if j.type == "R"]
    small = Dist.from_band(-1e-3, 1e-3)
    out = [NS(source="dh", joint_list=names, name=None,
              params={"theta": small, "d": Dist.from_band(-0.1, 0.1),
                      "a": Dist.from_band(-0.1, 0.1), "alpha": small, "beta": small}),
           NS(source="twist", joint_list=names, name=None,
              params={"wx": small, "vy": Dist.from_band(-0.1, 0.1)}),
           NS(source="actuation", joint_list=names, name=None,
              values={n: (small if j.type == "R" else Dist.from_band(-0.1, 0.1))
                      for n, j in zip(names, joints)})]
    if rev:
        out.append(NS(source="clearance", joint_list=rev, name=None,
                      hole_dist=Dist.from_band(0, 0.03, "truncnormal"),
                      shaft_dist=Dist.from_band(-0.02, 0.0, "truncnormal")))
    return out


def delta_for(srcs, rng, n):
    from screwerr.sampling import blocks as sampling

    dists = [p.dist for s in srcs for p in s.params]
    x = sampling.sample_params(dists, rng.random((n, len(dists))))
    parts, i = [], 0
    for s in srcs:
        parts.append(s.screw_coords(x[:, i:i + len(s.params)]))
        i += len(s.params)
    return np.concatenate(parts, axis=1)


@settings(max_examples=40, deadline=None)
@given(rows=st.lists(joint, min_size=1, max_size=7), seed=st.integers(0, 2**31 - 1))
def test_random_dh_arm_against_plain_product(rows, seed):
    chain, _ = build(rows, modified=False)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-3, 3, size=(4, len(rows))) * np.where(
        [r[4] == "P" for r in rows], 100.0, 1.0)
    table = [(th, d, a, al) for th, d, a, al, _t, _b in rows]
    ref = np.stack([dh_forward(table, qq, types=[r[4] for r in rows],
                               beta=[r[5] for r in rows]) for qq in q])
    np.testing.assert_allclose(chain.forward(q), ref, atol=1e-9)


@settings(max_examples=25, deadline=None)
@given(rows=st.lists(joint, min_size=1, max_size=6), modified=st.booleans(),
       seed=st.integers(0, 2**31 - 1))
def test_random_arm_kernel_reference_and_first_order(rows, modified, seed):
    chain, joints = build(rows, modified)
    srcs = build_sources(entries(joints), chain)
    rng = np.random.default_rng(seed)
    q = rng.uniform(-3, 3, size=(5, len(rows))) * np.where(
        [r[4] == "P" for r in rows], 100.0, 1.0)
    prop = SerialPropagator(chain, srcs, q)
    d = delta_for(srcs, rng, 8)
    np.testing.assert_allclose(prop.exact(d), prop.exact_reference(d), atol=1e-10, rtol=1e-8)
    h = 1e-6
    fd = (prop.exact_reference(h * d) - prop.exact_reference(-h * d)) / (2 * h)
    comp = [0, 1, 2, 4, 5, 6]
    scale = 1 + np.abs(fd[..., comp]).max()
    np.testing.assert_allclose(prop.linear(d)[..., comp], fd[..., comp], atol=1e-6 * scale)
