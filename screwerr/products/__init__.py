"""Result products: one module each, with the interface of :mod:`.base`.

:data:`REGISTRY` names them (``module:Class``) in the order they write; a product that
applies to a plan (its ``applies``) takes part in the run. Imported only when a run
starts, so that commands that run nothing stay light.
"""

from __future__ import annotations

import importlib

REGISTRY = [
    "elastic_stats:ElasticStats",        # statistics of a random payload's deflection
    "cloud:Cloud",                       # cloud.parquet, samples.parquet
    "summary:Summary",                   # summary.parquet, summary.csv
    "model_difference:ModelDifference",  # model: both
    "capability:Capability",             # capability.parquet (spec:)
    "iso9283:ISO9283",                   # iso9283.parquet (sampling.nested)
    "worstcase:WorstCase",               # worstcase.parquet
    "contributions:Contributions",       # contributions.parquet
    "stiffness:Stiffness",               # stiffness.parquet (compliance:)
    "loads:Loads",                       # loads.parquet (loads:)
    "workbook:Workbook",                 # summary.xlsx (--xlsx)
]


def product_classes() -> list:
    """The product classes of :data:`REGISTRY`, in order."""
    out = []
    for entry in REGISTRY:
        module, cls = entry.split(":")
        out.append(getattr(importlib.import_module(f"screwerr.products.{module}"), cls))
    return out


def for_plan(plan) -> list:
    """The products a run of ``plan`` makes, ready to begin."""
    return [p(plan) for p in product_classes() if p.applies(plan)]


def __getattr__(name):                   # screwerr.products.Finished, .Product
    if name in ("Finished", "Product"):
        from screwerr.products import base

        return getattr(base, name)
    raise AttributeError(name)
