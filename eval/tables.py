"""Tables in HUMOS's format (Tab. 1 methods x five metrics, Tab. 3 ablations), a simulation
table, a projection table (when the rows have one) and a cross-check table, from the runner's
rows; CSV, JSON summary and markdown."""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from pathlib import Path

from humos_sim.io import atomic_write_bytes

KINEMATIC_COLUMNS = [  # (key, header, better)
    ("penetrate_cm", "Penetrate (cm) ↓", "low"), ("float_cm", "Float (cm) ↓", "low"),
    ("skate_pct", "Skate (%) ↓", "low"), ("dyn_stability_pct", "Dyn. Stability (%) ↑", "high"),
    ("bos_dist_cm", "BoS Dist (cm) ↓", "low"),
]
SIM_COLUMNS = [
    ("sim_unassisted_success", "success unassisted (%)"), ("sim_unassisted_time_to_fall_s", "time to fall (s)"),
    ("sim_assisted_mpjpe_mm", "MPJPE assisted (mm)"), ("sim_assisted_residual_force_pct_bw", "residual force (% BW)"),
    ("sim_assisted_floor_support_pct_bw", "floor support assisted (% BW)"),
]
PROJECTION_COLUMNS = [  # eval.runner.projection_metrics (docs/projection.md)
    ("proj_success", "success projected (%)"), ("proj_mpjpe_mm", "MPJPE projected (mm)"),
    ("proj_hinge_deviation_deg", "hinge correction (deg)"), ("proj_root_deviation_mm", "root correction (mm)"),
] + [("proj_" + key, head) for key, head, _ in KINEMATIC_COLUMNS]
"""The projection's table: projected success, MPJPE, correction, and the five kinematic metrics
of the realised motion."""
CROSSCHECK_COLUMNS = [
    ("cc_zmp_vs_inverse_dynamics_mm_median", "‖A−B‖ median (mm)"),
    ("cc_vertex_zmp_vs_inverse_dynamics_mm_median", "‖A′−B‖ median (mm)"),
    ("cc_humos_variant_vs_inverse_dynamics_mm_median", "‖A_humos−B‖ median (mm)"),
    ("cc_zmp_vs_sim_cop_mm_median", "‖A−C‖ median (mm)"),
    ("cc_estimated_cop_vs_sim_cop_mm_median", "‖D−C‖ median (mm)"),
    ("cc_sim_zmp_vs_sim_cop_mm_median", "‖E−C‖ median (mm)"),
]


def _mean(values) -> float | None:
    vals = [float(v) for v in values if v is not None and not (isinstance(v, float) and math.isnan(v))]
    return sum(vals) / len(vals) if vals else None


def _fmt(v) -> str:
    return "–" if v is None else f"{v:.2f}"


def group_means(rows: list[dict], keys: list[str], by: str = "method",
                order: Sequence[str] = ()) -> dict[str, dict[str, float | None]]:
    """Mean of each key per group of ok rows; groups named in ``order`` come first, in that order."""
    groups: dict[str, list[dict]] = {name: [] for name in order}
    for r in rows:
        if r.get("status") == "ok":
            groups.setdefault(r[by], []).append(r)
    out = {}
    for name, rs in groups.items():
        if not rs:
            continue
        means = {}
        for k in keys:
            vals = [r.get(k) for r in rs]
            if k.endswith("_success"):
                vals = [100.0 * float(v) for v in vals if v is not None]
            means[k] = _mean(vals)
        out[name] = means | {"items": len(rs)}
    return out


def method_label(method: str) -> str:
    """``humos:runs/x/train/<config>/model.pt`` -> ``humos:<config>``; other names unchanged."""
    if method.startswith("humos:") and method.endswith("model.pt"):
        return "humos:" + Path(method[len("humos:"):]).parent.name
    return method


def markdown_table(title: str, means: dict, columns) -> str:
    heads = [c[1] for c in columns]
    lines = [f"### {title}", "", "| method | items | " + " | ".join(heads) + " |",
             "|---|---:|" + "---:|" * len(heads)]
    for name, m in means.items():
        lines.append(f"| {method_label(name)} | {m['items']} | " + " | ".join(_fmt(m[c[0]]) for c in columns) + " |")
    return "\n".join(lines) + "\n"


def simulation_title(rows: list[dict]) -> str:
    """The simulation table's title, naming a soft vertical assist where the rows used one."""
    soft = sorted({r["sim_assisted_vertical_timeconst_s"] for r in rows
                   if r.get("sim_assisted_vertical_timeconst_s") is not None})
    if not soft:
        return "Simulation (MuJoCo PD tracking)"
    return f"Simulation (MuJoCo PD tracking; vertical assist time constant {', '.join(f'{t:g}' for t in soft)} s)"


def verdict_table(rows: list[dict], order: Sequence[str] = ()) -> str:
    """Plausibility verdict per (method, identity) of the ok rows with one (``verdict_plausible``,
    ``verdict_failed``: ``eval.verdict.kinematic_verdict``): items, plausible share and the most
    frequent failing criterion with its count (methods in ``order`` first)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    rank = {name: i for i, name in enumerate(order)}
    for r in rows:
        if r.get("status") == "ok" and "verdict_plausible" in r:
            groups.setdefault((r["method"], r["identity"]), []).append(r)
    lines = ["### Plausibility verdict (kinematic criteria, shipped calibration; docs/plausibility.md)", "",
             "| method | identity | items | plausible (%) | most frequent failure |", "|---|---|---:|---:|---|"]
    for (method, identity), rs in sorted(groups.items(), key=lambda kv: (rank.get(kv[0][0], len(rank)), kv[0])):
        failures: dict[str, int] = {}
        for r in rs:
            for name in filter(None, str(r.get("verdict_failed") or "").split(",")):
                failures[name] = failures.get(name, 0) + 1
        top = min(failures.items(), key=lambda kv: (-kv[1], kv[0])) if failures else None
        share = 100.0 * sum(bool(r["verdict_plausible"]) for r in rs) / len(rs)
        lines.append(f"| {method_label(method)} | {identity} | {len(rs)} | {share:.1f} | "
                     + ("–" if top is None else f"{top[0]} ({top[1]})") + " |")
    return "\n".join(lines) + "\n"


def build_tables(rows: list[dict], order: Sequence[str] = ()) -> dict[str, str]:
    """The markdown tables, one row per method (those in ``order`` first, in that order)."""
    def means(keys):
        return group_means(rows, keys, order=order)

    kin = [c[0] for c in KINEMATIC_COLUMNS]
    tables = {"tab1": markdown_table("Tab. 1 — kinematic physics metrics (seed format)",
                                     means(kin), KINEMATIC_COLUMNS)}
    ablations = {k: v for k, v in means(kin).items() if k.startswith("humos")}
    if len(ablations) > 1:
        tables["tab3"] = markdown_table("Tab. 3 — ablations", ablations, KINEMATIC_COLUMNS)
    if any("sim_unassisted_success" in r for r in rows):
        tables["sim"] = markdown_table(simulation_title(rows), means([c[0] for c in SIM_COLUMNS]), SIM_COLUMNS)
    if any("proj_success" in r for r in rows):
        tables["projection"] = markdown_table("Projection (unassisted, searched controls; the realised motion's "
                                              "kinematic metrics)", means([c[0] for c in PROJECTION_COLUMNS]),
                                              PROJECTION_COLUMNS)
    tables["crosscheck"] = markdown_table("Cross-check: analytic ZMP vs inverse dynamics vs simulator",
                                          means([c[0] for c in CROSSCHECK_COLUMNS]), CROSSCHECK_COLUMNS)
    if any("verdict_plausible" in r for r in rows):
        tables["verdict"] = verdict_table(rows, order)
    failed = [r for r in rows if r.get("status") != "ok"]
    if failed:
        tables["failures"] = "### Failed items\n\n" + "\n".join(
            f"- `{r['key']}`: {r.get('failure_reason', '')}" for r in failed) + "\n"
    return tables


def write_tables(rows: list[dict], out: str | Path, order: Sequence[str] = ()) -> dict[str, str]:
    """results.csv (one row per item, sorted by key), summary.json and tables.md (methods in
    ``order`` first, in that order: the order they were asked for)."""
    out = Path(out)
    rows = sorted(rows, key=lambda r: r["key"])
    fields = sorted({k for r in rows for k in r if k != "traceback"})
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    writer.writeheader()
    writer.writerows(rows)
    atomic_write_bytes(out / "results.csv", buf.getvalue().encode())
    tables = build_tables(rows, order)
    projected = [c[0] for c in PROJECTION_COLUMNS] if any("proj_success" in r for r in rows) else []
    summary = {
        "items": len(rows), "failed": sum(r.get("status") != "ok" for r in rows),
        "by_method": group_means(rows, [c[0] for c in KINEMATIC_COLUMNS] + [c[0] for c in SIM_COLUMNS]
                                 + [c[0] for c in CROSSCHECK_COLUMNS] + projected, order=order),
    }
    atomic_write_bytes(out / "summary.json", json.dumps(summary, indent=2).encode())
    atomic_write_bytes(out / "tables.md", "\n".join(tables.values()).encode())
    return tables
