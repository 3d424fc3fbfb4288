"""Terminal rendering with rich: the only place that prints."""

from __future__ import annotations

import math
import sys

from rich.console import Console
from rich.markup import escape
from rich.table import Table
from rich.text import Text


class _Lazy:
    """A rich console bound to the current sys.stdout/stderr at each use (CI logs and
    test runners swap them); 120 columns where there is no terminal."""

    def __init__(self, stderr: bool) -> None:
        self.stderr = stderr

    def _console(self) -> Console:
        stream = sys.stderr if self.stderr else sys.stdout
        width = None if stream.isatty() else 120
        return Console(file=stream, highlight=False, width=width)

    def __getattr__(self, name):
        return getattr(self._console(), name)


out = _Lazy(stderr=False)
err = _Lazy(stderr=True)

COLUMN_LABELS = {
    "dx_mm": "dx [mm]", "dy_mm": "dy [mm]", "dz_mm": "dz [mm]", "dpos_mm": "|dp| [mm]",
    "rx_rad": "rx [rad]", "ry_rad": "ry [rad]", "rz_rad": "rz [rad]",
    "drot_rad": "|dr| [rad]",
    "dx_el_mm": "dx elastic [mm]", "dy_el_mm": "dy elastic [mm]",
    "dz_el_mm": "dz elastic [mm]", "dpos_el_mm": "|dp| elastic [mm]",
    "rx_el_rad": "rx elastic [rad]", "ry_el_rad": "ry elastic [rad]",
    "rz_el_rad": "rz elastic [rad]", "drot_el_rad": "|dr| elastic [rad]",
}


def fmt(v) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "-"
    np = sys.modules.get("numpy")                  # not loaded: v is no numpy scalar
    kinds = (int, float) if np is None else (int, float, np.integer, np.floating)
    if isinstance(v, bool) or not isinstance(v, kinds):
        return escape(str(v))                        # a hand-edited run.json
    return f"{v:.4g}"


def compiling(seconds: float) -> None:
    """The line before numba compiles the kernels (first run only): on stderr, whether
    or not it is a terminal, so that a run that seems stuck says why."""
    err.print(f"compiling kernels (one time, about {seconds:.0f} s) ...", soft_wrap=True)


class Grid:
    """A table whose numbers are never cut short (no '…'): a rich table with column
    widths chosen so that no cell is narrower than its longest word (text wraps at
    spaces, numbers stay whole). Where the columns do not fit the width side by side
    they are split into consecutive tables, each led by the first column; where not
    even two columns fit, vertical: one block of ``header  value`` lines per row.

    Cells are rich markup, as for :class:`rich.table.Table`."""

    def __init__(self, title: str | None = None, caption: str | None = None) -> None:
        self.title, self.caption = title, caption
        self.columns: list[tuple[str, str]] = []
        self.rows: list[tuple[str, ...]] = []

    def add_column(self, header: str = "", justify: str = "left") -> None:
        self.columns.append((header, justify))

    def add_row(self, *cells: str) -> None:
        self.rows.append(tuple(cells))

    def _cells(self, cols: list[int]) -> list[tuple]:
        return [tuple(self.columns[j][0] for j in cols)] + \
            [tuple(r[j] if j < len(r) else "" for j in cols) for r in self.rows]

    def _table(self, cols: list[int], widths: list[int], first: bool, last: bool) -> Table:
        t = Table(title=self.title if first else None, title_justify="left",
                  caption=self.caption if last else None, caption_justify="left")
        for j, w in zip(cols, widths):
            h, just = self.columns[j]
            t.add_column(h, justify=just, width=w, overflow="fold")
        for r in self._cells(cols)[1:]:
            t.add_row(*r)
        return t

    def across(self, max_width: int) -> list[Table] | None:
        """The table across, in as few consecutive tables as needed (each led by the
        first column, text columns kept at least 16 wide where they can be), or None
        where not even two columns fit side by side."""
        def fits(cols):
            return (_widths(self._cells(cols), max_width, comfortable=True) or
                    (_widths(self._cells(cols), max_width) if len(cols) <= 2 else None))

        n = len(self.columns)
        groups, cur = [], [0]
        if fits(cur) is None:
            return None
        for j in range(1, n):
            if fits(cur + [j]) is not None:
                cur.append(j)
            elif len(cur) > 1 and fits([0, j]) is not None:
                groups.append(cur)
                cur = [0, j]
            else:
                return None
        groups.append(cur)
        return [self._table(g, fits(g), k == 0, k == len(groups) - 1)
                for k, g in enumerate(groups)]

    def tall(self, max_width: int) -> Table:
        """One block per row: ``header  value`` lines (values fold if they must)."""
        pairs = [[(h, v) for (h, _j), v in zip(self.columns, r)] for r in self.rows]
        widths = _widths([p for rows in pairs for p in rows] or [("", "")], max_width)
        t = Table(title=self.title, title_justify="left", caption=self.caption,
                  caption_justify="left", show_header=False)
        t.add_column(style="bold", overflow="fold", width=widths[0] if widths else None)
        t.add_column(overflow="fold", width=widths[1] if widths else None)
        for rows in pairs:
            for k, (h, v) in enumerate(rows):
                t.add_row(h, v, end_section=k == len(rows) - 1)
        return t

    def __rich_console__(self, console, options):
        tables = self.across(options.max_width)
        if tables is None:
            yield self.tall(options.max_width)
        elif len(tables) == 1:
            yield tables[0]
        else:                                       # the caption below them all
            tables[-1].caption = None
            yield from tables
            if self.caption:
                yield Text.from_markup(self.caption, style="table.caption")


def _widths(rows: list, max_width: int, comfortable: bool = False) -> list[int] | None:
    """Content widths of the columns of a default rich table (padding 1, borders) of
    ``rows`` (markup cells) within ``max_width``: each column as wide as its widest
    cell where all fit, else at least its longest word (``comfortable``: and at least
    16, or its widest cell if less), the room left going to the columns cut most; None
    where that does not fit."""
    from rich.cells import cell_len

    n = max(len(r) for r in rows)
    nat, word = [1] * n, [1] * n
    for r in rows:
        for j, c in enumerate(r):
            plain = Text.from_markup(c).plain if isinstance(c, str) else str(c)
            nat[j] = max(nat[j], *(cell_len(line) for line in plain.split("\n")))
            word[j] = max(word[j], *(cell_len(w) for w in plain.split() or [""]))
    if comfortable:
        word = [min(nw, max(w, 16)) for nw, w in zip(nat, word)]
    room = max_width - (3 * n + 1)                   # padding and borders
    if sum(nat) <= room:
        return nat
    if sum(word) > room:
        return None
    widths = list(word)
    for _ in range(room - sum(widths)):
        j = max(range(n), key=lambda k: nat[k] - widths[k])
        if nat[j] <= widths[j]:
            break
        widths[j] += 1
    return widths


class RecordError(Exception):
    """A run record (run.json) without a key the summary reads, or with a list or a
    value where a mapping belongs: an old, foreign or hand-edited file."""

    def __init__(self, path: str, problem: str | None = None) -> None:
        self.path, self.problem = path, problem
        super().__init__(self.message(None))

    def message(self, results_dir) -> str:
        what = (f"has no key '{self.path}'" if self.problem is None else
                f"has '{self.path}' {self.problem}")
        where = f"results directory '{results_dir}': run.json" if results_dir else \
            "run record"
        return (f"{where} {what}, which the summary reads; it was written by another "
                "version of screwerr or edited by hand: run 'screwerr run' again to "
                "rewrite it")


def _kind(v) -> str:
    return {dict: "a mapping", list: "a list", str: "text", type(None): "null"}.get(
        type(v), f"a {type(v).__name__}")


class _Rec:
    """A read-only view of a run record: a missing key, or a key into something that is
    not a mapping, raises :class:`RecordError` naming its dotted path."""

    __slots__ = ("_v", "_path")

    def __init__(self, value, path: str = "") -> None:
        self._v, self._path = value, path

    def _at(self, key) -> str:
        return f"{self._path}.{key}" if self._path else str(key)

    def _wrap(self, value, key):
        return _Rec(value, self._at(key)) if isinstance(value, (dict, list)) else value

    def _need(self, cls, what: str) -> None:
        if not isinstance(self._v, cls):
            raise RecordError(self._path or "run.json", f"as {_kind(self._v)}, not {what}")

    def __getitem__(self, key):
        if isinstance(key, int) and isinstance(self._v, list):
            if not -len(self._v) <= key < len(self._v):
                raise RecordError(self._at(key))
        else:
            self._need(dict, "a mapping")
            if key not in self._v:
                raise RecordError(self._at(key))
        return self._wrap(self._v[key], key)

    def get(self, key, default=None):
        self._need(dict, "a mapping")
        return self._wrap(self._v[key], key) if key in self._v else default

    def items(self):
        self._need(dict, "a mapping")
        return [(k, self._wrap(v, k)) for k, v in self._v.items()]

    def __iter__(self):
        if isinstance(self._v, dict):
            return iter(list(self._v))
        self._need(list, "a list")
        return iter([self._wrap(v, i) for i, v in enumerate(self._v)])

    def __len__(self) -> int:
        return len(self._v)

    def __bool__(self) -> bool:
        return bool(self._v)

    def __contains__(self, key) -> bool:
        return key in self._v


def _fit_kind(src) -> tuple[str, str] | None:
    """(designation, kind) of a clearance source's ISO fit (``fit: {designation,
    kind}`` of a run.json source or of ``describe_sources``), read defensively."""
    fit = src.get("fit") if isinstance(src, dict) else None
    if not isinstance(fit, dict) or not isinstance(fit.get("kind"), str):
        return None
    return str(fit.get("designation") or "?"), fit["kind"]


def _fit_notes(sources) -> list[str]:
    """One line per source whose ISO fit is not a clearance fit: a sample whose pin is
    not smaller than its hole has no play (MODEL.md 3.3)."""
    out = []
    for s in sources if isinstance(sources, list) else []:
        fk = _fit_kind(s)
        if fk is None or fk[1] not in ("transition", "interference"):
            continue
        joints = s.get("joints")
        on = f" on {', '.join(map(str, joints))}" if isinstance(joints, list) and joints \
            else ""
        what = ("some samples have no play (pin not smaller than the hole)"
                if fk[1] == "transition" else "no sample has play: this entry adds no error")
        article = "an" if fk[1] == "interference" else "a"
        out.append(f"[yellow]note:[/] tolerance entry {escape(str(s.get('entry', '?')))}, "
                   f"{escape(fk[0])}{escape(on)}, is {article} {fk[1]} fit: {what}")
    return out


def error(message: str) -> None:
    err.print(f"[bold red]error:[/] {escape(message)}", soft_wrap=True)


def run_summary(rec: dict, out_dir: str | None = None) -> None:
    """The summary table of a finished run (from its run.json record). A record without a
    key this reads raises :class:`RecordError` before anything is printed."""
    parts: list = []
    _run_summary(_Rec(rec), out_dir, lambda *a, **k: parts.append((a, k)))
    for a, k in parts:
        out.print(*a, **k)


def _run_summary(rec: _Rec, out_dir: str | None, emit) -> None:
    tm = rec["trajectory_max"]
    title = (f"{rec['name']}: {rec['samples']} samples x {rec['n_poses']} poses, "
             f"model {rec['model']}, seed {rec['seed']}")
    t = Grid(title=escape(title))
    t.add_column("error")
    for h in ("min", "p50", "p95", "p99", "max", "max at pose", "t [s]"):
        t.add_column(escape(h), justify="right")
    for col in rec["columns"]:
        base = col[:-4] if col.endswith("_lin") else col
        label = COLUMN_LABELS.get(base, base) + (" (1st order)" if col != base else "")
        s = tm[col]
        mx = s["max"]
        t.add_row(escape(label), fmt(s["min"]["value"]), fmt(s["p50"]["value"]),
                  fmt(s["p95"]["value"]), fmt(s["p99"]["value"]), fmt(mx["value"]),
                  str(mx["pose"]) if mx["pose"] is not None else "-",
                  fmt(mx.get("t_s")))
    emit(t)
    emit("min: smallest per-pose minimum along the trajectory; p50..max: largest "
              "per-pose value.", style="dim")
    if "dpos_el_mm" in rec["columns"]:
        emit("dx .. |dr|: the total error, geometric and elastic; the elastic rows: the "
             "deflection under load alone", style="dim")
    elastic_summary(rec, emit)
    q = rec.get("quantiles")
    if q and q["method"] != "exact":
        eb = q["error_bound"]
        how = str(q["method"]).partition("(")[2].rstrip(")") or escape(str(q["method"]))
        emit(f"p50/p95/p99 from streaming histograms, {how}: "
                  f"within {fmt(eb.get('dpos_mm'))} mm (|dp|) and {fmt(eb.get('drot_rad'))} "
                  "rad (|dr|) of the exact sample quantiles", style="dim")
    piv = rec.get("p99_intervals") or {}
    if piv:
        parts = [f"{escape(COLUMN_LABELS.get(c.split('_lin')[0], c))} {fmt(v['ci_low'])} .. "
                 f"{fmt(v['ci_high'])} (pose {v['pose']})" for c, v in piv.items()
                 if not c.endswith("_lin")]
        if parts:
            emit("95 % interval of the largest p99: " + "; ".join(parts), style="dim")
    auto = rec.get("auto_samples")
    if auto:
        last = auto["rounds"][-1] if auto["rounds"] else {}
        state = "reached" if auto["reached"] else "NOT reached (max_samples hit)"
        emit(f"samples: auto — precision {state} after {last.get('samples')} samples "
                  f"in {len(auto['rounds'])} rounds")
    conv = rec.get("convergence")
    if conv is not None:
        n = conv["not_converged"]
        if n:
            emit(f"[yellow]warning:[/] perturbed forward kinematics did not converge for "
                      f"{n} sample-poses on {conv['poses_affected']} poses (most: "
                      f"{conv['worst_pose_not_converged']} at pose {conv['worst_pose']}); "
                      f"they are flagged converged = false in cloud.parquet and left out "
                      f"of every statistic (summary column not_converged)")
        else:
            emit(f"perturbed forward kinematics: every sample-pose converged (Newton "
                      f"steps below {conv['tolerance_mm']:g} mm)", style="dim")
    bad = rec.get("invalid_sample_poses", 0) - (conv["not_converged"] if conv else 0)
    if bad > 0:
        emit(f"[yellow]warning:[/] {bad} sample-poses gave non-finite errors and are "
                  "left out of the statistics (see the count column of the summary)")
    md = rec.get("model_difference")
    if md:
        emit("exact - first order: max |diff| "
                  f"{fmt(md['dpos_mm']['max_abs'])} mm in |dp|, "
                  f"{fmt(md['drot_rad']['max_abs'])} rad in |dr|")
    tim = rec.get("timings", {})
    if tim:
        comp = tim.get("compile_s", 0)
        if comp > 1.0:
            emit(f"(first run after installing: {comp:.1f} s compiling the kernels, "
                      "cached from now on)", style="dim")
        emit(f"time {tim.get('total_s', 0):.2f} s "
                  f"({rec.get('throughput_sample_poses_per_s', 0):.3g} sample-poses/s "
                  f"sampled, propagated and summarised)", style="dim")
    wcr = rec.get("worst_case")
    if wcr:
        p, r = wcr["dpos_mm"], wcr["drot_rad"]
        emit(f"worst case over the tolerance region (first order, certified): "
                  f"|dp| {fmt(p['value'])} mm at pose {p['pose']} (exact model there "
                  f"{fmt(p['exact_at_extreme'])}), |dr| {fmt(r['value'])} rad at pose "
                  f"{r['pose']} (exact {fmt(r['exact_at_extreme'])})")
    iso = rec.get("iso9283")
    if iso:
        tmx = iso["trajectory_max"]
        emit(f"ISO 9283 over {iso['units']} units x {iso['motions']} motions: accuracy "
                  f"AP p95 {fmt(tmx['AP_mm']['p95']['value'])} mm (pose "
                  f"{tmx['AP_mm']['p95']['pose']}), repeatability RP p95 "
                  f"{fmt(tmx['RP_mm']['p95']['value'])} mm (pose "
                  f"{tmx['RP_mm']['p95']['pose']}); orientation RPa/RPb/RPc p95 "
                  + "/".join(fmt(tmx[f"RP{a}_rad"]["p95"]["value"]) for a in "abc")
                  + " rad")
    for note in _fit_notes(rec._v.get("sources")):
        emit(note)
    contributors(rec.get("contributions"), emit=emit)
    capability(rec.get("capability"), emit=emit)
    checks(rec.get("checks", []), emit=emit)
    if out_dir:
        emit(f"results in {escape(str(out_dir))}")
    if rec._v.get("cloud_url"):
        emit(f"error cloud in {escape(str(rec._v['cloud_url']))} (cloud.parquet/, "
             f"samples.parquet/: {rec._v.get('cloud_partitions')} parts each)")
    ex = rec._v.get("execution")
    if isinstance(ex, dict) and ex.get("tasks"):
        emit(f"ran on the Dask cluster at {escape(str(ex.get('scheduler')))}: "
             f"{ex.get('tasks')} task{'s' * (ex.get('tasks') != 1)} on "
             f"{ex.get('workers_used')} of {ex.get('cluster_workers')} "
             f"worker{'s' * (ex.get('cluster_workers') != 1)}")


def elastic_summary(rec: _Rec, emit) -> None:
    """The elastic budget beside the geometric one, the least stiffness and the largest
    effort of every actuator."""
    if "dpos_el_mm" in rec["columns"]:
        tm = rec["trajectory_max"]
        el_p, el_r = tm["dpos_el_mm"]["max"], tm["drot_el_rad"]["max"]
        emit(f"elastic deflection under load: |dp| up to {fmt(el_p['value'])} mm (pose "
             f"{el_p['pose']}), |dr| up to {fmt(el_r['value'])} rad (pose "
             f"{el_r['pose']})")
    st = rec._v.get("stiffness")
    if isinstance(st, dict) and st.get("least"):
        least = st["least"]
        emit("least stiffness along the trajectory: " + ", ".join(
            f"k{a} {fmt(least[f'k{a}_N_per_mm']['value'])} N/mm (pose "
            f"{least[f'k{a}_N_per_mm']['pose']})" for a in "xyz"))
    ld = rec._v.get("loads")
    if isinstance(ld, dict) and ld.get("warning"):
        emit(f"[yellow]warning:[/] inertial loads: {escape(str(ld['warning']))}")
    if isinstance(ld, dict) and ld.get("efforts_max"):
        t = Grid(title="largest effort per drive (what it applies)")
        for h, j in (("actuator", "left"), ("effort", "right"), ("unit", "left"),
                     ("at pose", "right"), ("t [s]", "right")):
            t.add_column(h, justify=j)
        for c, v in ld["efforts_max"].items():
            name, unit = (c[4:-4], "N mm") if c.endswith("_Nmm") else (c[2:-2], "N")
            t.add_row(escape(name), fmt(v["value"]), unit, str(v["pose"]), fmt(v["t_s"]))
        emit(t)
    work = (rec._v.get("contributions") or {}).get("el_work")
    if work:
        def what(r) -> str:
            kind = "beam" if "beams" in str(r["source"]) else "drive"
            return f"{kind} {escape(str(r['parameter']))}"

        elements = [r for r in work if str(r["source"]).startswith("compliance.")]
        shown = [r for r in elements if r["share"] >= 0.005][:8]
        rest = sum(r["share"] for r in elements) - sum(r["share"] for r in shown)
        emit("where the deflection comes from (share of the compliance work along the "
             "trajectory): " + ", ".join(f"{what(r)} {100 * r['share']:.0f}%"
                                         for r in shown)
             + (f", the other {len(elements) - len(shown)} {100 * rest:.0f}%"
                if len(elements) > len(shown) else ""))


def contributors(contrib: dict | None, top: int = 5, emit=None) -> None:
    """Ranked first-order contributors to the mean square errors along the trajectory."""
    if not contrib:
        return
    t = Grid(title="largest contributors (first order)",
             caption="share of the mean square error along the trajectory")
    for h in ("#", "to |dp|^2", "share", "to |dr|^2", "share"):
        t.add_column(escape(h), justify="right" if h in ("#", "share") else "left")
    pos, rot = contrib.get("dpos_mm_ms", []), contrib.get("drot_rad_ms", [])
    for i in range(min(top, max(len(pos), len(rot)))):
        a = pos[i] if i < len(pos) else None
        b = rot[i] if i < len(rot) else None
        t.add_row(str(i + 1),
                  escape(a["parameter"]) if a else "", f"{a['share']:.1%}" if a else "",
                  escape(b["parameter"]) if b else "", f"{b['share']:.1%}" if b else "")
    (emit or out.print)(t)


def capability(cap: dict | None, emit=None) -> None:
    """Out-of-spec fractions (whole trajectory) and the smallest per-pose Cpk."""
    if not cap:
        return
    t = Grid(title="capability against spec (95 % exact intervals)")
    for h in ("output", "limit", "out of spec (any pose)", "ppm", "95 % CI ppm",
              "worst pose", "min Cpk", "at pose"):
        t.add_column(escape(h), justify="left" if h == "output" else "right")
    for out_, c in cap.items():
        t.add_row(escape(out_), fmt(c["limit"]), f"{c['n_out']} / {c['n_samples']}",
                  fmt(c["ppm"]), f"{fmt(1e6 * c['ci_low'])} .. {fmt(1e6 * c['ci_high'])}",
                  str(c["worst_pose"]), fmt(c["min_cpk"]), str(c["min_cpk_pose"]))
    (emit or out.print)(t)


def checks(results: list[dict], emit=None) -> None:
    emit = emit or out.print
    for c in results:
        if c["passed"]:
            emit(f"[green]PASS[/] {escape(c['check'])}  (value {fmt(c['value'])} at pose "
                      f"{c['pose']})")
        elif c.get("value") is None:
            emit(f"[red]FAIL[/] {escape(c['check'])}  "
                      f"({escape(str(c.get('reason', 'no value')))})")
        else:
            emit(f"[red]FAIL[/] {escape(c['check'])}  (value {fmt(c['value'])} at pose "
                      f"{c['pose']})")


def sweep_summary(summary: dict, out_dir: str) -> None:
    """One row per sweep point: swept values, headline statistics, checks."""
    df = summary["table"]
    t = Grid(title=f"sweep {summary['name']}: {len(df)} points ({summary['mode']})")
    cols = ["point"] + summary["keys"] + ["dpos_mm_p99", "dpos_mm_max", "drot_rad_p99",
                                           "drot_rad_max", "checks_passed"]
    for c in cols:
        t.add_column(escape(c), justify="right")
    for _, row in df.iterrows():
        cells = []
        for c in cols:
            v = row[c]
            if c == "checks_passed":
                cells.append("[red]ERROR[/]" if row.get("status") == "error" else
                             "[green]PASS[/]" if v else "[red]FAIL[/]")
            elif isinstance(v, float):
                cells.append(fmt(v))
            else:
                cells.append(escape(str(v)))
        t.add_row(*cells)
    out.print(t)
    for p in summary.get("points", []):
        if p.get("status") == "error":
            err.print(f"[red]point {p['point']} failed to run[/] (exit {p['exit_code']}): "
                      f"{escape(str(p.get('error')))}")
    out.print(f"results in {out_dir} (sweep.parquet, sweep.csv, point-NNN/)")


def fit(fit_obj) -> None:
    t = Grid(title=f"ISO 286 fit {fit_obj.nominal_mm:g} {fit_obj.hole}/{fit_obj.shaft}")
    for h in ("", "lower [um]", "upper [um]"):
        t.add_column(escape(h), justify="right" if h else "left")
    t.add_row(f"hole {fit_obj.hole}", f"EI {fit_obj.hole_EI_um:+g}", f"ES {fit_obj.hole_ES_um:+g}")
    t.add_row(f"shaft {fit_obj.shaft}", f"ei {fit_obj.shaft_ei_um:+g}",
              f"es {fit_obj.shaft_es_um:+g}")
    t.add_row("clearance", f"{fit_obj.clearance_min_um:+g}", f"{fit_obj.clearance_max_um:+g}")
    out.print(t)
    out.print(f"{fit_obj.kind} fit")


def validation(plan, info: dict) -> None:
    """What `screwerr validate` prints: mechanism, poses, sources."""
    chain = plan.chain
    cfg = plan.cfg
    out.print(f"[bold]{cfg.name}[/]: {cfg.source_path} is valid "
              f"(config hash {cfg.config_hash[:12]})")
    if chain is None:
        _parallel_mechanism(plan)
    else:
        t = Grid(title=f"mechanism: serial, convention {chain.convention}")
        keys = list(chain.description[0].keys()) if chain.description else []
        for k in keys:
            t.add_column(k)
        for d in chain.description:
            t.add_row(*[_val(d[k]) for k in keys])
        out.print(t)
    out.print("lengths in mm, angles in rad", style="dim")
    tr = Grid(title=f"trajectory: {plan.trajectory.n_poses} poses "
                    f"({cfg.trajectory.kind})")
    for h in ("pose", "t [s]", "x [mm]", "y [mm]", "z [mm]"):
        tr.add_column(escape(h), justify="right")
    for row in info["poses"]:
        tr.add_row(*[fmt(v) if not isinstance(v, str) else v for v in row])
    out.print(tr)
    ts = Grid(title=f"error sources: {info['n_params']} sampled parameters")
    fits = [_fit_kind(s) or _config_fit(cfg, s) for s in info["sources"]]
    for h in ("#", "source", "label", "joints", "parameters") + (("fit",) if any(fits)
                                                                else ()):
        ts.add_column(h)
    for s, fk in zip(info["sources"], fits):
        cells = [str(s["entry"]), s["source"], s["label"], ", ".join(s["joints"]),
                 str(len(s["parameters"]))]
        if any(fits):
            cells.append("" if fk is None else
                         escape(f"{fk[0]}: {fk[1]}") if fk[1] == "clearance" else
                         f"[yellow]{escape(fk[0])}: {fk[1]}[/]")
        ts.add_row(*cells)
    out.print(ts)
    for note in _fit_notes([dict(s, fit={"designation": fk[0], "kind": fk[1]})
                            for s, fk in zip(info["sources"], fits) if fk is not None]):
        out.print(note)
    _mechanics(plan)
    out.print(f"sampling: {plan.samples} samples, method {plan.method}, seed {plan.seed}; "
              f"model {plan.model}; output {plan.out_dir}")
    for c in cfg.checks:
        out.print(f"check: {c.text}")


def _mechanics(plan) -> None:
    """The elastic elements, the least stiffness and the loads of a study with
    ``loads:`` or ``compliance:``."""
    mech = plan.mechanics
    if mech is None:
        return
    comp = mech.compliance
    if comp is not None:
        t = Grid(title=f"compliance: {len(comp.names)} elastic elements",
                 caption="every other link and drive rigid, passive joints free")
        for h in ("element", "kind", "entry"):
            t.add_column(h)
        for name, src, c in zip(comp.names, comp.sources, comp.c):
            t.add_row(escape(name), "beam" if c.shape[-1] == 6 else "drive/joint",
                      escape(str(src)))
        out.print(t)
        k = comp.stiffness_axes()
        out.print("stiffness at the tool point along the trajectory: " + "; ".join(
            f"{a} {fmt(float(k[:, j].min()))}..{fmt(float(k[:, j].max()))} {u}"
            for j, (a, u) in enumerate((("kx", "N/mm"), ("ky", "N/mm"), ("kz", "N/mm"),
                                        ("krx", "N mm/rad"), ("kry", "N mm/rad"),
                                        ("krz", "N mm/rad")))))
    if mech.wrench is not None:
        import numpy as np

        f = np.linalg.norm(mech.wrench[:, :3], axis=1)
        rec = mech.loads_record
        pay = f"payload {fmt(rec.get('payload_mass_kg'))} kg" + (
            " (random)" if rec.get("random_payload") else "")
        out.print(f"loads: {pay}; tool force {fmt(float(f.min()))}..{fmt(float(f.max()))}"
                  f" N along the trajectory; inertial loads "
                  f"{'on' if rec.get('inertial') else 'off'}")
        if mech.elastic is not None:
            d = np.linalg.norm(mech.elastic.d_nominal[:, :3], axis=1)
            out.print(f"elastic deflection at the nominal load: |dp| up to "
                      f"{fmt(float(d.max()))} mm")


def _parallel_mechanism(plan) -> None:
    """Limbs of a parallel mechanism: joints base to platform, actuators, sites."""
    prop = plan.propagator
    mech = prop.mech
    geo = ", ".join(f"{k} {_val(v)}" for k, v in mech.description.items()
                    if not isinstance(v, list))
    t = Grid(title=f"mechanism: {mech.kind}, {len(mech.limbs)} limbs, "
                   f"{mech.dof} actuators ({', '.join(mech.actuators)})"
                   + (f"; {geo}" if geo else ""))
    for h in ("limb", "joints (base to platform)", "actuated", "closure"):
        t.add_column(h)
    forms = mech.limb_forms()
    for limb, form in zip(mech.limbs, forms):
        t.add_row(limb.name, " - ".join(f"{g.kind} {g.name}" for g in limb.groups),
                  ", ".join(dict.fromkeys(limb.actuated[k] for k in sorted(limb.actuated))),
                  "distance" if form is not None else
                  ("rotation" if mech.spherical else "full"))
    out.print(t)
    out.print(f"exact model: {prop.solver} Newton solver, steps to "
              f"{prop.tolerance_mm:g} mm", style="dim")
    if len(prop.q_act):
        import numpy as np

        units = ["deg" if jt == "R" else "mm" for jt in mech.actuator_types]
        lo = [np.degrees(v) if u == "deg" else v for v, u in
              zip(prop.q_act.min(axis=0), units)]
        hi = [np.degrees(v) if u == "deg" else v for v, u in
              zip(prop.q_act.max(axis=0), units)]
        out.print("actuator commands along the trajectory: " + "; ".join(
            f"{a} {fmt(a0)}..{fmt(a1)} {u}" for a, a0, a1, u in
            zip(mech.actuators, lo, hi, units)))


def _config_fit(cfg, src) -> tuple[str, str] | None:
    """(designation, kind) of the ISO fit of a clearance entry, from the config (where
    ``describe_sources`` does not give it)."""
    try:
        entry = cfg.tolerances[int(src["entry"])]
    except (AttributeError, IndexError, KeyError, TypeError, ValueError):
        return None
    kind = getattr(getattr(entry, "fit_obj", None), "kind", None)
    if not isinstance(kind, str):
        return None
    return str(getattr(entry, "fit", None) or "?"), kind


def _val(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_val(x) for x in v) + "]"
    return str(v)
