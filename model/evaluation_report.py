"""The evaluation's report: the acceptance criteria, Markdown tables with 95 % intervals, the plot.

`model.evaluate` computes one results dictionary per evaluation set (the synthetic test split, the
real validation and test splits); this module turns them into the Markdown report and the PNG.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

_COLUMNS = ("0.5s", "1.0s", "1.5s", "2.0s", "mean")


def acceptance(res: dict) -> list[tuple[str, bool, str]]:
    """The shipped weights' acceptance criteria (model/weights/MODEL_CARD.md) on these results, those of
    a real split (`res["real"]`) or of a synthetic one: (criterion, holds, the figures). "Baseline" at a
    horizon is the lower of zero and constant velocity there."""
    o, out = res["overall"], []

    def get(name, kind, col):
        return o[name][kind][col] if name in o else float("nan")

    m_path, m_pose = get("model", "path", "mean"), get("model", "pose", "mean")
    zv_pose = get("zero_velocity", "pose", "mean")
    if res.get("real"):
        for col in ("1.0s", "2.0s"):
            base = min(get("zero_velocity", "path", col), get("constant_velocity", "path", col))
            m = get("model", "path", col)
            out.append((f"path error at {col} <= 0.9 x the better baseline", m <= 0.9 * base,
                        f"{m:.1f} vs 0.9 x {base:.1f} = {0.9 * base:.1f} mm"))
        worse = [c for c in _COLUMNS[:4] if get("model", "pose", c) > get("zero_velocity", "pose", c)]
        out.append(("pose error <= zero velocity's at 0.5, 1, 1.5 and 2 s", not worse,
                    " / ".join(f"{get('model', 'pose', c):.1f} vs {get('zero_velocity', 'pose', c):.1f}"
                               for c in _COLUMNS[:4]) + " mm"))
        out.append(("mean pose error <= 0.9 x zero velocity", m_pose <= 0.9 * zv_pose,
                    f"{m_pose:.1f} vs 0.9 x {zv_pose:.1f} = {0.9 * zv_pose:.1f} mm"))
        p = res["plausibility"].get("model", {})
        slide, deep = p.get("true_stance_slide_mm_per_frame_mean", float("nan")), p.get("frames_deeper_than_1cm_pct",
                                                                                         float("nan"))
        out.append(("foot slide on true stance frames <= 2 mm/frame", slide <= 2.0, f"{slide:.2f} mm/frame"))
        out.append(("forecast frames with a foot > 1 cm below the surface <= 1 %", deep <= 1.0, f"{deep:.2f} %"))
    else:
        cv_path = get("constant_velocity", "path", "mean")
        out.append(("mean path error <= 0.85 x constant velocity", m_path <= 0.85 * cv_path,
                    f"{m_path:.1f} vs 0.85 x {cv_path:.1f} = {0.85 * cv_path:.1f} mm"))
        out.append(("mean pose error <= 0.85 x zero velocity", m_pose <= 0.85 * zv_pose,
                    f"{m_pose:.1f} vs 0.85 x {zv_pose:.1f} = {0.85 * zv_pose:.1f} mm"))
        gt, wo = get("model_gt_contacts", "path", "mean"), get("model_without_contacts", "path", "mean")
        out.append(("mean path: ground-truth contacts <= predicted contacts < w/o contact", gt <= m_path < wo,
                    f"{gt:.1f} <= {m_path:.1f} < {wo:.1f} mm"))
        cq = res.get("contact_quality", {})
        if "stage1" in cq and "repeat_last_map" in cq:
            s1, rep = cq["stage1"], cq["repeat_last_map"]
            out.append(("stage 1 future contact-map MSE < repeat the last map",
                        s1["future_map_mse"] < rep["future_map_mse"],
                        f"{s1['future_map_mse']:.3g} vs {rep['future_map_mse']:.3g}"))
            out.append(("stage 1 contact F1 > repeat the last map", s1["f1"] > rep["f1"],
                        f"{s1['f1']:.3f} vs {rep['f1']:.3f}"))
    wo = get("model_without_contacts", "path", "mean")
    out.append(("predicted contacts beat w/o contact on mean path by >= 5 %", m_path <= 0.95 * wo,
                f"{m_path:.1f} vs 0.95 x {wo:.1f} = {0.95 * wo:.1f} mm"))
    return out


def _cell(r: dict, kind: str, col: str) -> str:
    value = r[kind].get(col, float("nan"))
    ci = r.get(f"{kind}_ci", {}).get(col)
    if ci is None or not np.all(np.isfinite(ci)):
        return f"{value:.1f}"
    return f"{value:.1f} ({ci[0]:.0f}–{ci[1]:.0f})"


def error_table(rows: dict) -> list[str]:
    """One row per method: path and pose error at each horizon and the mean, with 95 % intervals."""
    head = "| method | " + " | ".join(f"path {c}" for c in _COLUMNS) + " | " + \
           " | ".join(f"pose {c}" for c in _COLUMNS) + " |"
    lines = [head, "|" + "---|" * (1 + 2 * len(_COLUMNS))]
    for name, r in rows.items():
        if isinstance(r, dict) and "path" in r:
            cells = [_cell(r, "path", c) for c in _COLUMNS] + [_cell(r, "pose", c) for c in _COLUMNS]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return lines


def _table(title: str, columns, rows) -> list[str]:
    """A titled Markdown table: a blank line, the title, the header, a row per tuple of cells."""
    return (["", title, "", "| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
            + ["| " + " | ".join(row) + " |" for row in rows])


def set_markdown(res: dict, title: str, level: str = "##") -> list[str]:
    """One evaluation set: acceptance, the overall and per-behaviour tables, contact quality, plausibility."""
    sub = level + "#"
    out = [f"{level} {title}", "", f"{res['windows']} windows from {res.get('clips', '?')} clips; each cell is "
           "the mean (mm) and its bootstrap 95 % interval over clips.", "",
           f"{sub} Acceptance", "", "| criterion | holds | figures |", "|---|---|---|"]
    out += [f"| {c} | {'yes' if ok else '**no**'} | {fig} |" for c, ok, fig in acceptance(res)]
    out += ["", f"{sub} Forecast error (mm), all {res['windows']} windows", ""] + error_table(res["overall"])
    for tag, rows in res["per_behaviour"].items():
        clips = f", {rows['clips']} clips" if "clips" in rows else ""
        out += ["", f"{sub} {tag} ({rows['windows']} windows{clips})", ""] + error_table(rows)
    if res["contact_quality"]:
        out += _table(f"{sub} Contact quality (future frames, against the generator's labels)",
                      ("predictor", "precision", "recall", "F1", "F1 vs true-map flags", "contact-point error (mm)",
                       "future map MSE"),
                      [(k, f"{q['precision']:.3f}", f"{q['recall']:.3f}", f"{q['f1']:.3f}",
                        f"{q['f1_vs_true_map_flags']:.3f}", f"{q['contact_point_error_mm']:.1f}",
                        f"{q['future_map_mse']:.5f}") for k, q in res["contact_quality"].items()])
    out += _table(f"{sub} Physical plausibility of the predicted motion",
                  ("method", "stance slide mean (mm/frame)", "p95", "slide on true stance frames (mm/frame)",
                   "depth below surface mean (mm)", "max", "frames with a foot > 1 cm deep (%)"),
                  [(name, f"{p['stance_slide_mm_per_frame_mean']:.2f}", f"{p['stance_slide_mm_per_frame_p95']:.2f}",
                    f"{p['true_stance_slide_mm_per_frame_mean']:.2f}",
                    f"{p['depth_below_surface_mm_mean']:.2f}", f"{p['depth_below_surface_mm_max']:.1f}",
                    f"{p['frames_deeper_than_1cm_pct']:.2f}") for name, p in res["plausibility"].items()])
    return out


def summary_table(sets: dict[str, dict]) -> list[str]:
    """Every set in one table: windows, and the model against the baselines (mean path and pose, mm)."""
    names = ("model", "zero_velocity", "constant_velocity", "damped_constant_velocity")
    out = ["| set | windows | clips | " + " | ".join(f"{n} path / pose" for n in names) + " |",
           "|" + "---|" * (3 + len(names))]
    for title, res in sets.items():
        o = res["overall"]
        cells = [f"{o[n]['path']['mean']:.0f} / {o[n]['pose']['mean']:.0f}" if n in o else "–" for n in names]
        out.append(f"| {title} | {res['windows']} | {res.get('clips', '?')} | " + " | ".join(cells) + " |")
    return out


def markdown(sets: dict[str, dict]) -> str:
    """The whole report: a summary over the sets, then each set's tables."""
    out = ["# Evaluation", "", "Mean path and pose error (mm) over the 2 s forecast, per set:", ""]
    out += summary_table(sets)
    for title, res in sets.items():
        out += [""] + set_markdown(res, title)
    return "\n".join(out) + "\n"


def plot(sets: dict[str, dict], path: Path, fps: float = 30.0) -> None:
    """Error against horizon: one row of (path, pose) panels per set."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(sets), 2, figsize=(11, 3.6 * len(sets)), squeeze=False)
    for row, (title, res) in zip(axes, sets.items()):
        for name, per in res["_per_frame"].items():
            t = (np.arange(len(per["path"])) + 1) / fps
            row[0].plot(t, per["path"], label=name)
            row[1].plot(t, per["pose"], label=name)
        for ax, what in zip(row, ("path error (mm)", "pose error (mm)")):
            ax.set_xlabel("horizon (s)")
            ax.set_title(f"{title}: {what}")
            ax.grid(alpha=0.3)
        row[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
