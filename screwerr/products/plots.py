"""``screwerr plot``: PNG figures of a results directory (matplotlib, headless).

For a run directory (``run.json``):

- ``errors.png``: every error column along the trajectory — the per-pose min..max band,
  the mean, p95/p99 (p50 too for the norms) and the first-order worst-case envelope;
- ``cloud_worst_pose.png``: the error cloud at the pose with the largest p99 of
  ``|dp|``, projected on the xy, xz and yz planes (position error, mm);
- ``contributors.png``: a Pareto chart of the parameters' shares of the mean square
  position error along the trajectory (bars and cumulative line).

For a sweep directory (``sweep.json``): ``sweep.png``, the headline statistics against
each swept value.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

LABELS = {"dx_mm": "dx [mm]", "dy_mm": "dy [mm]", "dz_mm": "dz [mm]",
          "dpos_mm": "|dp| [mm]", "rx_rad": "rx [rad]", "ry_rad": "ry [rad]",
          "rz_rad": "rz [rad]", "drot_rad": "|dr| [rad]"}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_results(results_dir: str | Path, out_dir: str | Path | None = None) -> list[Path]:
    """Write the figures of a run or sweep directory; returns the PNG paths. Figures
    written into the results directory itself join its manifest (so the next run into
    it knows them as screwerr's).

    A run.json or sweep.json without a key the figures need (an old or hand-edited
    file), or a results file that is missing, raises InputError naming the directory
    and the key or file."""
    from screwerr.results.transaction import add_files

    d = Path(results_dir)
    paths = _plot(d, out_dir)
    if Path(out_dir or d).resolve() == d.resolve():
        add_files(d, paths)
    return paths


def _plot(results_dir: Path, out_dir: str | Path | None) -> list[Path]:
    from screwerr.errors import InputError
    from screwerr.results.writers import read_run

    d = Path(results_dir)
    out = Path(out_dir) if out_dir else d
    if (d / "sweep.json").is_file():
        return [_sweep(d, out)]
    if not (d / "run.json").is_file():
        raise InputError(f"results directory '{d}' has no run.json or sweep.json; expected "
                         "the output of 'screwerr run' or 'screwerr sweep'")
    rec = _Record(read_run(d), d, "run.json")
    for key in ("name", "samples", "model"):       # all that is read, before any figure
        rec[key]
    col = _cloud_column(rec)
    if rec["trajectory_max"][col]["p99"]["pose"] is not None:
        rec["trajectory_max"][col]["p99"]["t_s"]
    if rec.get("contributions"):
        for r in rec["contributions"].list("dpos_mm_ms"):
            r["parameter"], r["share"]
    cols = _error_columns(rec)
    summary = _file(d, "summary.parquet")
    import pyarrow.parquet as pq

    have = set(pq.read_schema(summary).names)
    need = ["t_s"] + [f"{c}_{st}" for c in cols for st in ("min", "max", "mean", "p50",
                                                          "p95", "p99")]
    lacking = [n for n in need if n not in have]
    if lacking:
        raise InputError(f"results directory '{d}': summary.parquet has no column "
                         f"'{lacking[0]}'; run screwerr again to rewrite it")
    out.mkdir(parents=True, exist_ok=True)
    paths = [_errors(d, rec, out), _cloud(d, rec, out)]
    if rec.get("contributions"):
        paths.append(_contributors(rec, out))
    if rec.get("loads"):
        paths.append(_efforts(d, rec, out))
    if rec.get("stiffness"):
        paths += [_stiffness(d, rec, out), _stiffness_map(d, rec, out)]
    return [p for p in paths if p is not None]


class _Record:
    """A run.json or sweep.json record whose missing keys raise InputError naming the
    results directory and the key's dotted path."""

    def __init__(self, value, d: Path, name: str, path: str = "") -> None:
        self.value, self.d, self.name, self.path = value, d, name, path

    def _missing(self, key, problem: str | None = None):
        from screwerr.errors import InputError

        at = f"{self.path}.{key}" if self.path else str(key)
        what = f"has no key '{at}'" if problem is None else f"has '{at}' {problem}"
        return InputError(f"results directory '{self.d}': {self.name} {what}, which the "
                          "figures need; it was written by another version of screwerr or "
                          "edited by hand: run screwerr again to rewrite it")

    def __getitem__(self, key):
        v = self.value
        if isinstance(v, list) and isinstance(key, int):
            ok = -len(v) <= key < len(v)
        elif isinstance(v, dict):
            ok = key in v
        else:
            raise self._missing(key, f"inside {type(v).__name__}, not a mapping")
        if not ok:
            raise self._missing(key)
        x = v[key]
        at = f"{self.path}.{key}" if self.path else str(key)
        return _Record(x, self.d, self.name, at) if isinstance(x, (dict, list)) else x

    def get(self, key, default=None):
        return self[key] if isinstance(self.value, dict) and key in self.value else default

    def list(self, key) -> list:
        """A list value (of plain values or records)."""
        v = self[key]
        if not isinstance(v, _Record) or not isinstance(v.value, list):
            raise self._missing(key, "not a list")
        return [v[i] for i in range(len(v.value))]

    def __bool__(self) -> bool:
        return bool(self.value)


def _error_columns(rec: _Record) -> list[str]:
    cols = [str(c) for c in rec.list("columns")]
    if not cols:
        raise rec._missing("columns", "empty")
    return cols


def _cloud_column(rec: _Record) -> str:
    return "dpos_mm" if "dpos_mm" in _error_columns(rec) else "dpos_mm_lin"


def _file(d: Path, name: str) -> Path:
    from screwerr.errors import InputError

    f = d / name
    if not (f.is_file() or (f.is_dir() and name.endswith(".parquet"))):  # a dataset
        raise InputError(f"results directory '{d}' has no {name}, which the figures "
                         "need; run screwerr again to rewrite the directory")
    return f


def _save(fig, path: Path) -> Path:
    from screwerr.results.writers import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    _plt().close(fig)
    return path


def _errors(d: Path, rec: dict, out: Path) -> Path:
    import pandas as pd

    plt = _plt()
    s = pd.read_parquet(_file(d, "summary.parquet"))
    t = s["t_s"].to_numpy()
    wc = pd.read_parquet(d / "worstcase.parquet") if (d / "worstcase.parquet").is_file() \
        else None
    cols = [c for c in _error_columns(rec) if not c.endswith("_lin") and "_el_" not in c] \
        or [c for c in _error_columns(rec) if "_el_" not in c]
    elastic = "dpos_el_mm" in _error_columns(rec)
    fig, axes = plt.subplots(4, 2, figsize=(12, 11), sharex=True)
    for ax, c in zip(axes.T.ravel(), cols):
        base = c[:-4] if c.endswith("_lin") else c
        ax.fill_between(t, s[f"{c}_min"], s[f"{c}_max"], color="C0", alpha=0.15,
                        label="min..max" + (" (total)" if elastic else ""))
        if elastic:
            el = base.replace("_mm", "_el_mm").replace("_rad", "_el_rad")
            ax.fill_between(t, s[f"{el}_min"], s[f"{el}_max"], color="C4", alpha=0.25,
                            label="elastic min..max")
            ax.plot(t, s[f"{el}_mean"], color="C4", lw=1.8, ls="-.", zorder=5,
                    label="elastic mean")
        ax.plot(t, s[f"{c}_mean"], color="C0", lw=1, label="mean")
        if base in ("dpos_mm", "drot_rad"):
            ax.plot(t, s[f"{c}_p50"], color="C2", lw=1, label="p50")
        ax.plot(t, s[f"{c}_p95"], color="C1", lw=1, ls="--", label="p95")
        ax.plot(t, s[f"{c}_p99"], color="C3", lw=1, ls="--", label="p99")
        if wc is not None:
            if f"{base}_wc_max" in wc:
                ax.plot(t, wc[f"{base}_wc_max"], color="k", lw=0.8, ls=":",
                        label="worst case")
                ax.plot(t, wc[f"{base}_wc_min"], color="k", lw=0.8, ls=":")
            elif f"{base}_wc" in wc:
                ax.plot(t, wc[f"{base}_wc"], color="k", lw=0.8, ls=":", label="worst case")
        ax.set_ylabel(LABELS.get(base, base))
        ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    what = "total error (geometric and elastic)" if elastic else "error"
    fig.suptitle(f"{rec['name']}: {what} along the trajectory ({rec['samples']} samples, "
                 f"model {rec['model']})")
    fig.tight_layout()
    return _save(fig, out / "errors.png")


def _cloud(d: Path, rec: dict, out: Path) -> Path | None:
    import pyarrow.parquet as pq

    plt = _plt()
    col = _cloud_column(rec)
    pose = rec["trajectory_max"][col]["p99"]["pose"]
    if pose is None:
        return None
    sfx = "" if col == "dpos_mm" else "_lin"
    names = [f"d{a}_mm{sfx}" for a in "xyz"]
    tab = pq.read_table(_file(d, "cloud.parquet"), columns=names,
                        filters=[("pose", "=", pose)])
    if tab.num_rows == 0:
        return None
    xyz = np.column_stack([tab.column(n).to_numpy() for n in names])
    fig, axes = plt.subplots(1, 3, figsize=(13, 4.4))
    for ax, (i, j) in zip(axes, [(0, 1), (0, 2), (1, 2)]):
        ax.scatter(xyz[:, i], xyz[:, j], s=2, alpha=0.35, color="C0", linewidths=0)
        ax.set_xlabel(f"d{'xyz'[i]} [mm]")
        ax.set_ylabel(f"d{'xyz'[j]} [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.grid(alpha=0.3)
    t = rec["trajectory_max"][col]["p99"]["t_s"]
    fig.suptitle(f"{rec['name']}: position error cloud at pose {pose} (t = {t:g} s, largest "
                 f"p99 of |dp|), {len(xyz)} samples")
    fig.tight_layout()
    return _save(fig, out / "cloud_worst_pose.png")


def _contributors(rec: dict, out: Path, top: int = 15) -> Path:
    plt = _plt()
    ranked = rec["contributions"].list("dpos_mm_ms")[:top]
    names = [r["parameter"] for r in ranked]
    share = np.array([r["share"] for r in ranked])
    fig, ax = plt.subplots(figsize=(10, 4.8))
    x = np.arange(len(names))
    ax.bar(x, 100 * share, color="C0")
    ax.set_xticks(x, names, rotation=60, ha="right", fontsize=8)
    ax.set_ylabel("share of mean square |dp| [%]")
    ax2 = ax.twinx()
    ax2.plot(x, 100 * np.cumsum(share), color="C3", marker="o", ms=3)
    ax2.set_ylabel("cumulative [%]")
    ax2.set_ylim(0, 105)
    ax.set_title(f"{rec['name']}: largest contributors (first order, along the trajectory)")
    fig.tight_layout()
    return _save(fig, out / "contributors.png")


def _sweep(d: Path, out: Path) -> Path:
    import pandas as pd

    plt = _plt()
    from screwerr.errors import InputError

    try:
        meta = _Record(json.loads((d / "sweep.json").read_text(encoding="utf-8")), d,
                       "sweep.json")
    except (OSError, UnicodeDecodeError, ValueError) as e:
        raise InputError(f"results directory '{d}': cannot read sweep.json ({e}); "
                         "expected the output of 'screwerr sweep'") from None
    df = pd.read_parquet(_file(d, "sweep.parquet"))
    keys = [str(k) for k in meta.list("keys")]
    meta["name"]
    missing = [k for k in keys + ["dpos_mm_p99", "dpos_mm_max", "drot_rad_p99",
                                  "drot_rad_max"] if k not in df.columns]
    if missing:
        raise InputError(f"results directory '{d}': sweep.parquet has no column "
                         f"{', '.join(repr(k) for k in missing)}; run screwerr sweep again "
                         "to rewrite it")
    stats = ["dpos_mm_p99", "dpos_mm_max", "drot_rad_p99", "drot_rad_max"]
    fig, axes = plt.subplots(len(keys), 2, figsize=(11, 3.6 * len(keys)), squeeze=False)
    for row, key in zip(axes, keys):
        numeric = pd.api.types.is_numeric_dtype(df[key])
        levels = sorted(df[key].unique()) if numeric else list(dict.fromkeys(df[key]))
        pos = np.arange(len(levels)) if not numeric else np.array(levels, dtype=float)
        for ax, group in zip(row, (stats[:2], stats[2:])):
            for st in group:
                # other swept keys vary too: show the mean and the range per level
                g = df.groupby(key)[st]
                mean = g.mean().reindex(levels).to_numpy()
                lo, hi = g.min().reindex(levels).to_numpy(), g.max().reindex(levels).to_numpy()
                ax.plot(pos, mean, marker="o", label=st)
                ax.fill_between(pos, lo, hi, alpha=0.15)
            if not numeric:
                ax.set_xticks(pos, [str(v) for v in levels])
            ax.set_xlabel(key)
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        row[0].set_ylabel("mm")
        row[1].set_ylabel("rad")
    fig.suptitle(f"sweep {meta['name']}: headline statistics (mean and range over the "
                 "other swept keys)")
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    return _save(fig, out / "sweep.png")


def _efforts(d: Path, rec: dict, out: Path) -> Path:
    """The actuator efforts along the trajectory (loads.parquet): revolute and prismatic
    drives on their own axes."""
    import pandas as pd

    plt = _plt()
    L = pd.read_parquet(_file(d, "loads.parquet"))
    t = L["t_s"].to_numpy()
    torque = [c for c in L.columns if c.startswith("tau_") and c.endswith("_Nmm")]
    force = [c for c in L.columns if c.startswith("f_") and c.endswith("_N")]
    groups = [(g, lab) for g, lab in ((torque, "drive torque [N m]"),
                                      (force, "drive force [N]")) if g]
    fig, axes = plt.subplots(len(groups) + 1, 1, figsize=(11, 3.2 * (len(groups) + 1)),
                             sharex=True, squeeze=False)
    for ax, (g, lab) in zip(axes[:, 0], groups):
        for c in g:
            v = L[c].to_numpy() * (1e-3 if c.endswith("_Nmm") else 1.0)
            name = c[4:-4] if c.endswith("_Nmm") else c[2:-2]
            ax.plot(t, v, lw=1.2, label=name)
        ax.set_ylabel(lab)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, ncol=min(6, len(g)), loc="upper right")
    ax = axes[-1, 0]
    ax.plot(t, np.linalg.norm(L[["fx_N", "fy_N", "fz_N"]].to_numpy(), axis=1), color="C0",
            label="|force| [N]")
    ax.plot(t, 1e-3 * np.linalg.norm(L[["mx_Nmm", "my_Nmm", "mz_Nmm"]].to_numpy(), axis=1),
            color="C3", label="|moment| [N m] (about the tool point)")
    ax.set_ylabel("tool wrench")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper right")
    fig.suptitle(f"{rec['name']}: actuator efforts along the trajectory (virtual work, "
                 f"the drives' efforts)")
    fig.tight_layout()
    return _save(fig, out / "efforts.png")


def _stiffness(d: Path, rec: dict, out: Path) -> Path:
    """The axis stiffnesses along the trajectory (stiffness.parquet)."""
    import pandas as pd

    plt = _plt()
    S = pd.read_parquet(_file(d, "stiffness.parquet"))
    t = S["t_s"].to_numpy()
    fig, axes = plt.subplots(2, 1, figsize=(11, 6.4), sharex=True)
    for a in "xyz":
        axes[0].plot(t, S[f"k{a}_N_per_mm"], lw=1.2, label=f"k{a}")
        axes[1].plot(t, 1e-3 * S[f"kr{a}_Nmm_per_rad"], lw=1.2, label=f"kr{a}")
    axes[0].set_ylabel("stiffness [N/mm]")
    axes[1].set_ylabel("stiffness [N m/rad]")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        ax.set_yscale("log")
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"{rec['name']}: stiffness at the tool point along the trajectory "
                 f"(force along an axis over the deflection along it)")
    fig.tight_layout()
    return _save(fig, out / "stiffness.png")


def _stiffness_map(d: Path, rec: dict, out: Path) -> Path | None:
    """Where the poses form an x, y grid at one height and orientation (a
    ``cartesian-grid`` trajectory with one z): the X, Y, Z stiffness over the section,
    like seed 002's Fig. 8; else no figure."""
    import pandas as pd

    S = pd.read_parquet(_file(d, "stiffness.parquet"))
    P = pd.read_parquet(_file(d, "summary.parquet"), columns=["x_mm", "y_mm", "z_mm"])
    xs, ys = np.unique(P["x_mm"].round(9)), np.unique(P["y_mm"].round(9))
    if len(xs) < 2 or len(ys) < 2 or len(xs) * len(ys) != len(P) or \
            np.ptp(P["z_mm"]) > 1e-9 * max(1.0, float(np.abs(P["z_mm"]).max())):
        return None
    ix = np.searchsorted(xs, P["x_mm"].round(9))
    iy = np.searchsorted(ys, P["y_mm"].round(9))
    plt = _plt()
    fig, axes = plt.subplots(1, 3, figsize=(14, 4.4))
    for ax, a in zip(axes, "xyz"):
        Z = np.full((len(ys), len(xs)), np.nan)
        Z[iy, ix] = S[f"k{a}_N_per_mm"].to_numpy()
        cs = ax.contourf(xs, ys, Z, levels=14, cmap="viridis")
        fig.colorbar(cs, ax=ax, label=f"k{a} [N/mm]")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal")
        ax.set_title(f"{a.upper()} stiffness")
    fig.suptitle(f"{rec['name']}: stiffness map over the section z = "
                 f"{float(P['z_mm'].iloc[0]):g} mm")
    fig.tight_layout()
    return _save(fig, out / "stiffness_map.png")
