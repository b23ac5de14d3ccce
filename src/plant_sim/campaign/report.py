"""``DIR/report.md`` and its PNG figures, from the table alone.

Per controller: the success rate (:class:`plant_sim.campaign.spec.SuccessCriteria`), the RMS and
settling-time distributions, the fallback and passivity-violation counts; the ten worst runs with
the command that replays each; the Spearman rank correlation of every sampled parameter with
the RMS; and the controllers side by side on the same sampled plants.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.stats import spearmanr

from .sampling import parameter_columns, replay
from .spec import CampaignSpec
from .table import read_table

WORST = 10
TOP_PARAMETERS = 15


def _rms(r: dict[str, Any]) -> float:
    """A run's RMS for ranking: a run without one (an error, no steady window) ranks worst."""
    x = r.get("rms_m")
    return math.inf if r["status"] != "ok" or x is None or not math.isfinite(x) else float(x)


def _mm(x: float | None, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "-"
    return f"{1e3 * x:.{digits}g}"


def _pct(values: Sequence[float], q: float) -> float | None:
    v = [x for x in values if math.isfinite(x)]
    return float(np.percentile(v, q)) if v else None


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, constrained_layout=True)
    FigureCanvasAgg(fig)
    return fig


def _box(path: Path, data: dict[str, list[float]], *, title: str, ylabel: str, log: bool) -> Path:
    fig = _figure((8, 4.5))
    ax = fig.subplots()
    names = [c for c, v in data.items() if v]
    values = [data[c] for c in names]
    if values:
        if all(len(v) > 1 and np.ptp(v) > 0 for v in values):
            ax.violinplot(values, showmedians=True)
        ax.boxplot(values, widths=0.25, showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), [f"{c}\n(n={len(v)})" for c, v in zip(names, values, strict=True)])
    if log:
        ax.set_yscale("log")
    ax.set(title=title, ylabel=ylabel)
    ax.grid(True, axis="y", which="both", lw=0.3)
    fig.savefig(path, dpi=100)
    return path


def _spearman(rows: list[dict[str, Any]], columns: Sequence[str]) -> dict[str, float]:
    y = np.array([_rms(r) for r in rows])
    y = np.where(np.isfinite(y), y, np.nanmax(np.where(np.isfinite(y), y, np.nan), initial=0.0) * 10 + 1.0)
    out = {}
    for c in columns:
        x = np.array([np.nan if r.get(c) is None else float(r[c]) for r in rows])
        ok = np.isfinite(x)
        if ok.sum() < 3 or np.ptp(x[ok]) == 0 or np.ptp(y[ok]) == 0:
            continue
        rho = float(spearmanr(x[ok], y[ok]).statistic)
        if math.isfinite(rho):
            out[c] = rho
    return out


def write_report(spec: CampaignSpec, out: Path) -> Path:
    """Write out/report.md and its figures from the table; returns the report's path."""
    table = read_table(out)
    rows = [] if table is None else table.to_pylist()
    controllers = [c for c in spec.controllers if any(r["controller"] == c for r in rows)]
    by = {c: [r for r in rows if r["controller"] == c] for c in controllers}
    s = spec.success
    lines = [
        "# Robustness campaign",
        "",
        (
            f"Spec `{spec.source}` (digest {spec.digest()}): {spec.runs} sampled plants x {len(spec.controllers)} "
            f"controllers, {spec.duration_s:g} s each, base seed {spec.seed}, solver deadline "
            f"{'off' if spec.deadline_s == 0 else f'{spec.deadline_s:g} s'}. The table (`runs/`, Parquet) holds "
            f"{len(rows)} of {spec.runs * len(spec.controllers)} runs."
        ),
        "",
        (
            f"A run **succeeds** when it has settled to {_mm(s.settled_m)} mm (the error stays below it from some "
            f"time to the end), its RMS error over t >= {s.steady_from_s:g} s is below {_mm(s.rms_below_m)} mm, the "
            f"plant did not diverge, the state stayed finite, no joint left its position limit and no joint rate "
            f"exceeded {s.max_joint_rate_rad_s:g} rad/s."
        ),
        "",
        "## Per controller",
        "",
        (
            "| controller | runs | errors | success | RMS median / p90 (mm) | settling median / p90 (s), never "
            "| limit exceeded | runs with fallbacks (samples) | runs with passivity violations (samples) "
            "| wall median (s) |"
        ),
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for c in controllers:
        rs = by[c]
        n = len(rs)
        errors = sum(r["status"] != "ok" for r in rs)
        succ = sum(bool(r["success"]) for r in rs)
        rms = [_rms(r) for r in rs]
        settle = [r["settling_time_s"] for r in rs if r["status"] == "ok" and r["settling_time_s"] is not None]
        never = sum(r["status"] == "ok" and r["settling_time_s"] is None for r in rs)
        fb = [r["fallback_samples"] or 0 for r in rs]
        pv = [r["passivity_violations"] or 0 for r in rs]
        walls = [r["wall_time_s"] for r in rs if r["wall_time_s"] is not None]
        s_med, s_p90 = _pct(settle, 50), _pct(settle, 90)
        lines.append(
            f"| {c} | {n} | {errors} | {succ}/{n} ({100 * succ / n:.1f} %) | {_mm(_pct(rms, 50))} / "
            f"{_mm(_pct(rms, 90))} | {'-' if s_med is None else f'{s_med:.3f}'} / "
            f"{'-' if s_p90 is None else f'{s_p90:.3f}'}, {never} | {sum(bool(r['limit_exceeded']) for r in rs)} | "
            f"{sum(x > 0 for x in fb)} ({sum(fb)}) | "
            f"{sum(x > 0 for x in pv)} ({sum(pv)}) | {_pct(walls, 50) or 0:.2f} |"
        )
    rms_fig = _box(
        out / "rms.png",
        {c: [_rms(r) * 1e3 for r in by[c] if math.isfinite(_rms(r))] for c in controllers},
        title=f"RMS position error over t >= {s.steady_from_s:g} s (runs that ran to the end)",
        ylabel="mm",
        log=True,
    )
    settle_fig = _box(
        out / "settling.png",
        {
            c: [r["settling_time_s"] for r in by[c] if r["status"] == "ok" and r["settling_time_s"] is not None]
            for c in controllers
        },
        title=f"settling time to {_mm(s.settled_m)} mm (runs that settled)",
        ylabel="s",
        log=False,
    )
    lines += ["", f"![RMS]({rms_fig.name})", "", f"![settling]({settle_fig.name})", ""]

    errors = [r for r in rows if r["status"] != "ok"]
    if errors:
        lines += ["## Runs that did not run to the end", "", "| run | status | error |", "|---|---|---|"]
        for r in errors[:20]:
            first = (r["error"] or "").splitlines()[0][:160] if r["error"] else ""
            lines.append(f"| {r['run_id']} | {r['status']} | {first} |")
        if len(errors) > 20:
            lines.append(f"| ... | | {len(errors) - 20} more |")
        lines.append("")

    lines += _worst(rows, out)
    lines += _correlations(rows, controllers, by, out)
    lines += _side_by_side(rows, controllers, out)
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path


def _fault_text(r: dict[str, Any]) -> str:
    if not r.get("fault_kind"):
        return "none"
    scale = "" if r["fault_scale"] in (None, 1.0) else f" x{r['fault_scale']:.2f}"
    return f"{r['fault_kind']} {r['fault_target']}{scale} from {r['fault_from_s']:.2f} s"


def _settle_text(r: dict[str, Any]) -> str:
    x = r.get("settling_time_s")
    return "never" if x is None else f"{x:.3f} s"


def _worst(rows: list[dict[str, Any]], out: Path) -> list[str]:
    worst = sorted(rows, key=lambda r: (bool(r["success"]), -_rms(r), r["run_id"]))[:WORST]
    lines = [
        f"## The {len(worst)} worst runs",
        "",
        (
            "Failures first, then by RMS. Each command replays its run from the row alone (the plant config it "
            "names is written from the row into `replay/`; `pnmpc campaign SPEC --out DIR --replay RUN_ID` prints "
            "it for any row)."
        ),
        "",
    ]
    for r in worst:
        what = r["status"] if r["status"] != "ok" else ("success" if r["success"] else "failed")
        lines += [
            (
                f"- **{r['run_id']}** ({what}): RMS {_mm(r.get('rms_m'))} mm, settling "
                f"{_settle_text(r)}, fault "
                f"{_fault_text(r)}, delay {r['command_delay_samples']} samples"
            ),
            "",
            "  ```sh",
            f"  {replay(r, out / 'replay')}",
            "  ```",
        ]
    return [*lines, ""]


def _correlations(
    rows: list[dict[str, Any]], controllers: list[str], by: dict[str, list[dict[str, Any]]], out: Path
) -> list[str]:
    if not rows:
        return []
    bodies = sorted({k.split(".", 1)[1] for k in rows[0] if k.startswith("mass.")})
    columns = parameter_columns(bodies)
    rho = {c: _spearman(by[c], columns) for c in controllers}
    params = sorted({p for d in rho.values() for p in d}, key=lambda p: -max(abs(d.get(p, 0.0)) for d in rho.values()))
    top = params[:TOP_PARAMETERS]
    lines = [
        "## Which parameters matter",
        "",
        (
            "Spearman rank correlation of each sampled parameter with the RMS error, per controller (a run that "
            "did not run to the end ranks worst); the "
            f"{len(top)} largest in magnitude of {len(params)} that varied. With n runs, |rho| below about "
            "2/sqrt(n) is within noise."
        ),
        "",
    ]
    if not top:
        fig = _figure((6, 2))
        fig.text(0.5, 0.5, "no parameter varied over 3 runs or more of a controller", ha="center")
        fig.savefig(out / "spearman.png", dpi=100)
        return [*lines, "No parameter varied over 3 runs or more of a controller.", "", "![spearman](spearman.png)", ""]
    lines += ["| parameter | " + " | ".join(controllers) + " |", "|---|" + "---|" * len(controllers)]
    for p in top:
        lines.append(f"| {p} | " + " | ".join(f"{rho[c].get(p, math.nan):+.2f}" for c in controllers) + " |")
    fig = _figure((9, 0.35 * len(top) + 1.5))
    ax = fig.subplots()
    y = np.arange(len(top))
    h = 0.8 / max(len(controllers), 1)
    for k, c in enumerate(controllers):
        ax.barh(y + k * h, [rho[c].get(p, 0.0) for p in top], height=h, label=c)
    ax.set_yticks(y + 0.4 - h / 2, top)
    ax.invert_yaxis()
    ax.axvline(0.0, color="k", lw=0.5)
    ax.set(title="Spearman rank correlation with the RMS error", xlabel="rho", xlim=(-1, 1))
    ax.legend()
    fig.savefig(out / "spearman.png", dpi=100)
    return [*lines, "", "![spearman](spearman.png)", ""]


def _side_by_side(rows: list[dict[str, Any]], controllers: list[str], out: Path) -> list[str]:
    if len(controllers) < 2:
        return []
    plants: dict[int, dict[str, dict[str, Any]]] = {}
    for r in rows:
        plants.setdefault(int(r["plant"]), {})[r["controller"]] = r
    shared = {p: d for p, d in plants.items() if all(c in d for c in controllers)}
    ref = controllers[0]
    lines = [
        "## Side by side on the same plants",
        "",
        (
            f"{len(shared)} plants run by every controller. Against {ref}: on how many plants each one succeeds "
            f"where {ref} does (and the reverse), has the lower RMS, and the median of its RMS over {ref}'s."
        ),
        "",
        f"| controller | succeeds / {ref} fails | fails / {ref} succeeds | lower RMS than {ref} | median RMS ratio |",
        "|---|---|---|---|---|",
    ]
    for c in controllers[1:]:
        a = [(_rms(d[ref]), _rms(d[c]), bool(d[ref]["success"]), bool(d[c]["success"])) for d in shared.values()]
        wins = sum(x_c < x_r for x_r, x_c, _, _ in a)
        ratios = [x_c / x_r for x_r, x_c, _, _ in a if math.isfinite(x_r) and math.isfinite(x_c) and x_r > 0]
        lines.append(
            f"| {c} | {sum(sc and not sr for _, _, sr, sc in a)} | {sum(sr and not sc for _, _, sr, sc in a)} | "
            f"{wins}/{len(a)} | {np.median(ratios) if ratios else math.nan:.3g} |"
        )
    fig = _figure((7, 6))
    ax = fig.subplots()
    lo, hi = math.inf, 0.0
    for c in controllers[1:]:
        pts = [(_rms(d[ref]) * 1e3, _rms(d[c]) * 1e3) for d in shared.values()]
        pts = [(x, y) for x, y in pts if math.isfinite(x) and math.isfinite(y) and x > 0 and y > 0]
        if pts:
            xs, ys = zip(*pts, strict=True)
            ax.scatter(xs, ys, s=12, label=c)
            lo, hi = min(lo, *xs, *ys), max(hi, *xs, *ys)
    if hi > 0:
        ax.plot([lo, hi], [lo, hi], "k--", lw=0.6, label="equal")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.legend()
    ax.set(title="RMS error on the same plant", xlabel=f"{ref} (mm)", ylabel="other controller (mm)")
    fig.savefig(out / "side_by_side.png", dpi=100)
    return [*lines, "", "![side by side](side_by_side.png)", ""]
