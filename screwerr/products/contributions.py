"""Which tolerance dominates: first-order variance contributions (MODEL.md section 5).

With independent screw magnitudes ``delta_j`` (mean ``mu_j``, variance ``v_j``) and the
error Jacobian ``J(pose)``, a first-order error component ``y = J_y delta`` has

    Var(y) = sum_j J_yj^2 v_j,

exact for independent sources, so parameter ``g`` (the screws it drives) contributes
``sum_{j in g} J_yj^2 v_j`` and its *share* is that over ``Var(y)``.  For the position and
orientation error norms the reported output is the mean square about the nominal,
``E|dp|^2 = sum_j |J_pj|^2 v_j + |J_p mu|^2``: every parameter's variance term, plus one
row ``mean offset`` for the systematic part ``|J_p mu|^2`` (asymmetric bands, fixed
values).  Shares sum to 1 per pose and output.
"""

from __future__ import annotations

import numpy as np

from screwerr.products.base import Finished, Product
from screwerr.propagation.serial import COLUMNS

OUTPUTS = [c for c in COLUMNS if c not in ("dpos_mm", "drot_rad")] + ["dpos_mm_ms",
                                                                      "drot_rad_ms"]
_COMPONENT_ROWS = {"dx_mm": 0, "dy_mm": 1, "dz_mm": 2, "rx_rad": 3, "ry_rad": 4,
                   "rz_rad": 5}


def contributions(J: np.ndarray, sources, elastic=None, work=None) -> dict:
    """Variance contributions per pose, output and parameter.

    J: (P, 6, m) error Jacobian (rows dx, dy, dz, rx, ry, rz); sources: the error sources
    whose screws are J's columns, in order.  Returns ``{"groups": [(source label,
    parameter)], "outputs": OUTPUTS, "value": (P, n_outputs, n_groups + 1)}`` — absolute
    contributions in the output's unit squared, the last group being the mean offset.

    With loads and compliance (``elastic``, :class:`~screwerr.propagation.elastic.Elastic`)
    the error is the total: a random payload mass is one more parameter (its deflection
    per kg its column), the deterministic deflection part of the mean offset. ``work``:
    ``[(entry label, element name, (P,) work)]``, each compliance element's share of the
    compliance work ``w . C w`` (N*mm, its strain energy times 2): one more output,
    ``el_work``, whose groups are the elements.
    """
    P, _, m = J.shape
    mu, var, groups = [], [], []
    for src in sources:
        a, v = src.screw_moments()
        mu.append(a)
        var.append(v)
        groups += [(src.label, g) for g in src.screw_groups()]
    offset = np.zeros((P, 6))
    if elastic is not None:
        offset = elastic.d_nominal
        if elastic.random:
            J = np.concatenate([J, elastic.d_per_kg[:, :, None]], axis=2)
            d = [s for s in sources if s.kind == "payload"][0].params[0].dist
            # the mean mass's deflection is in d_nominal: the column adds its variance
            mu.append(np.zeros(1))
            var.append(np.array([d.variance()]))
            groups.append(("loads.payload", "mass_kg"))
            m += 1
    mu = np.concatenate(mu) if mu else np.zeros(0)
    var = np.concatenate(var) if var else np.zeros(0)
    keys = list(dict.fromkeys(groups))
    index = np.array([keys.index(g) for g in groups], dtype=int)
    per_screw = J * J * var[None, None, :]                      # (P, 6, m)
    G = len(keys)
    out = np.zeros((P, len(OUTPUTS), G + 1))
    agg = np.zeros((P, 6, G))
    for j in range(m):
        agg[:, :, index[j]] += per_screw[:, :, j]
    for o, name in enumerate(OUTPUTS[:6]):
        out[:, o, :G] = agg[:, _COMPONENT_ROWS[name], :]
    bias = np.einsum("prm,m->pr", J, mu) + offset              # (P, 6) mean error
    out[:, 6, :G] = agg[:, 0:3, :].sum(axis=1)
    out[:, 6, G] = (bias[:, 0:3] ** 2).sum(axis=1)
    out[:, 7, :G] = agg[:, 3:6, :].sum(axis=1)
    out[:, 7, G] = (bias[:, 3:6] ** 2).sum(axis=1)
    mean = ("(all sources)", "mean offset" if elastic is None else
            "mean offset (geometric and elastic)")
    if not work:
        return {"groups": keys + [mean], "outputs": OUTPUTS, "value": out}
    E = len(work)
    full = np.zeros((P, len(OUTPUTS) + 1, G + E + 1))
    full[:, :-1, :G] = out[:, :, :G]
    full[:, :-1, -1] = out[:, :, G]
    for e, (_label, _name, wk) in enumerate(work):
        full[:, -1, G + e] = wk
    return {"groups": keys + [(lab, name) for lab, name, _ in work] + [mean],
            "outputs": OUTPUTS + ["el_work"], "value": full}


def shares(value: np.ndarray) -> np.ndarray:
    """Contributions (..., n_groups) -> shares summing to 1 (0 where the total is 0)."""
    total = value.sum(axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(total > 0, value / np.where(total > 0, total, 1.0), 0.0)


def long_table(c: dict):
    """The ``contributions.parquet`` table: pose, source, parameter, output, share,
    contribution (output unit squared)."""
    import pandas as pd

    return pd.DataFrame(long_columns(c))


def long_columns(c: dict) -> dict[str, np.ndarray]:
    """:func:`long_table` as ``{column: array}`` (what the writer takes, no pandas)."""
    v = c["value"]
    P, O, G = v.shape
    sh = shares(v)
    src = np.array([g[0] for g in c["groups"]], dtype=object)
    par = np.array([g[1] for g in c["groups"]], dtype=object)
    return {
        "pose": np.repeat(np.arange(P, dtype=np.int64), O * G),
        "source": np.tile(src, P * O),
        "parameter": np.tile(par, P * O),
        "output": np.tile(np.repeat(np.array(c["outputs"], dtype=object), G), P),
        "share": sh.reshape(-1),
        "contribution": v.reshape(-1),
    }


def ranking(c: dict, output: str, top: int = 10) -> list[dict]:
    """Parameters ranked by their share of ``output`` along the whole trajectory (the
    contributions summed over poses), with the pose where each contributes most."""
    o = c["outputs"].index(output)
    v = c["value"][:, o, :]                                   # (P, G)
    total = v.sum()
    order = np.argsort(-v.sum(axis=0), kind="stable")[:top]
    if output == "el_work":                                   # the elements only
        order = [g for g in order if c["groups"][g][0].startswith("compliance.")]
    return [{"source": c["groups"][g][0], "parameter": c["groups"][g][1],
             "share": float(v[:, g].sum() / total) if total > 0 else 0.0,
             "max_share_pose": int(np.argmax(shares(v)[:, g]))} for g in order]


def ranking_by_source(c: dict, output: str) -> list[dict]:
    """Tolerance entries ranked by their share of ``output`` along the trajectory."""
    o = c["outputs"].index(output)
    v = c["value"][:, o, :].sum(axis=0)
    total = v.sum()
    by: dict[str, float] = {}
    for (src, _par), x in zip(c["groups"], v):
        by[src] = by.get(src, 0.0) + float(x)
    return [{"source": k, "share": (x / total) if total > 0 else 0.0}
            for k, x in sorted(by.items(), key=lambda kv: -kv[1])]


class Contributions(Product):
    """``contributions.parquet`` and run.json ``contributions``, ``contributions_by_source``."""

    name = "contributions"

    def finish(self, run: Finished, stage) -> dict:
        from screwerr.results.writers import units_from_columns, write_parquet

        plan = self.plan
        mech = plan.mechanics
        c = contributions(plan.propagator.jacobian, plan.sources, plan.elastic,
                          getattr(mech, "work", None))
        table = long_columns(c)
        units = units_from_columns(table,
                                   overrides={"contribution": "output unit squared (el_work: N*mm)"})
        write_parquet(stage / "contributions.parquet", table, units=units,
                      config_hash=plan.cfg.config_hash,
                      extra_meta={"model": "first order, independent sources"})
        outs = ("dpos_mm_ms", "drot_rad_ms") + (("el_work",) if "el_work" in c["outputs"]
                                                 else ())
        rec = {"contributions": {o: ranking(c, o, top=None if o == "el_work" else 10)
                                 for o in outs},
               "contributions_by_source": {o: ranking_by_source(c, o) for o in outs}}
        if plan.cfg.sampling.correlations:
            rec["contributions_note"] = ("shares assume independent parameters; the "
                                         "correlated groups of sampling.correlations are "
                                         "not accounted for in them")
        return rec
