"""Static, offline-readable reports of ``formation-env run`` and ``formation-env bench`` folders.

:func:`write_report` detects the folder kind from its manifest (``run.json`` or ``bench.json``)
and writes one file:

* HTML (default): a single self-contained page; figures, the GIF and the MP4 are embedded as
  ``data:`` URIs (``embed=False`` links them by relative path instead).
* Markdown: tables plus relative links to the figures (view it next to the folder).

Nothing is fetched from the network (no scripts, no web fonts). Units: MDE/MAX in millimetres,
times in seconds, clearances in metres, as labelled in the tables.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from formation_env.errors import ConfigError

__all__ = ["REPORT_FORMATS", "write_report", "render_report"]

REPORT_FORMATS = ("html", "md")

_MIME = {".png": "image/png", ".gif": "image/gif", ".svg": "image/svg+xml", ".mp4": "video/mp4",
         ".jpg": "image/jpeg", ".jpeg": "image/jpeg"}

_CSS = """
body{font-family:-apple-system,'Segoe UI',Helvetica,Arial,sans-serif;margin:2em auto;max-width:1100px;color:#222;
padding:0 1em;line-height:1.4}
h1{font-size:1.6em;margin-bottom:.2em}h2{border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0;font-size:.9em}th,td{border:1px solid #ccc;padding:.25em .6em}
th{background:#f3f3f3;text-align:left}td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{margin:1em 0}figcaption{color:#555;font-size:.9em}img,video{max-width:100%;height:auto;border:1px solid #eee}
code{background:#f6f6f6;padding:0 .2em}.meta{color:#555}details{margin:.8em 0}
"""


# ----------------------------------------------------------------------------------------------
# small builders
# ----------------------------------------------------------------------------------------------
def _fmt(v: Any, digits: int = 1) -> str:
    if v is None or v == "":
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "n/a" if not math.isfinite(v) else f"{v:.{digits}f}"
    return str(v)


def _pm(mean: float, std: float) -> str:
    return "n/a" if mean is None or not math.isfinite(mean) else f"{mean:.1f} ± {std:.1f}"


class _Doc:
    """Accumulates one report as HTML or Markdown."""

    def __init__(self, fmt: str, base: Path, embed: bool) -> None:
        self.fmt, self.base, self.embed = fmt, base, embed
        self.parts: list[str] = []

    def esc(self, text: Any) -> str:
        s = str(text)
        return html.escape(s) if self.fmt == "html" else s.replace("|", "\\|")

    def heading(self, text: str, level: int = 2) -> None:
        self.parts.append(f"<h{level}>{self.esc(text)}</h{level}>" if self.fmt == "html" else f"{'#' * level} {text}\n")

    def para(self, text: str, cls: str | None = None) -> None:
        if self.fmt == "html":
            attr = f' class="{cls}"' if cls else ""
            self.parts.append(f"<p{attr}>{self.esc(text)}</p>")
        else:
            self.parts.append(text + "\n")

    def table(self, head: Sequence[str], rows: Sequence[Sequence[Any]], numeric: Sequence[bool] | None = None) -> None:
        numeric = list(numeric or [False] * len(head))
        if self.fmt == "html":
            out = ["<table><thead><tr>" + "".join(f"<th>{self.esc(h)}</th>" for h in head) + "</tr></thead><tbody>"]
            for r in rows:
                cells = "".join(f'<td class="num">{self.esc(c)}</td>' if numeric[i] else f"<td>{self.esc(c)}</td>"
                                for i, c in enumerate(r))
                out.append(f"<tr>{cells}</tr>")
            out.append("</tbody></table>")
            self.parts.append("\n".join(out))
        else:
            lines = ["| " + " | ".join(self.esc(h) for h in head) + " |",
                     "|" + "|".join("---:" if n else "---" for n in numeric) + "|"]
            lines += ["| " + " | ".join(self.esc(c) for c in r) + " |" for r in rows]
            self.parts.append("\n".join(lines) + "\n")

    def _rel(self, path: Path) -> str:
        return Path(os.path.relpath(Path(path).resolve(), Path(self.base).resolve())).as_posix()

    def media(self, path: Path, caption: str) -> None:
        """An image or video (embedded as a data URI in HTML unless links were asked for)."""
        if not path.is_file():
            return
        mime = _MIME.get(path.suffix.lower(), "application/octet-stream")
        if self.fmt == "md":
            rel = self._rel(path)
            if mime.startswith("video"):
                self.parts.append(f"[{caption}]({rel})\n")
            else:
                self.parts.append(f"![{caption}]({rel})\n\n*{caption}*\n")
            return
        src = (f"data:{mime};base64,{base64.b64encode(path.read_bytes()).decode('ascii')}" if self.embed
               else html.escape(self._rel(path), quote=True))
        cap = self.esc(caption)
        if mime.startswith("video"):
            tag = f'<video controls loop muted src="{src}"></video>'
        else:
            tag = f'<img src="{src}" alt="{html.escape(caption, quote=True)}">'
        self.parts.append(f"<figure>{tag}<figcaption>{cap}</figcaption></figure>")

    def link(self, path: Path, text: str) -> None:
        rel = self._rel(path)
        if self.fmt == "html":
            self.parts.append(f'<p><a href="{html.escape(rel, quote=True)}">{self.esc(text)}</a></p>')
        else:
            self.parts.append(f"[{text}]({rel})\n")

    def details(self, summary: str, build: Any) -> None:
        if self.fmt == "html":
            self.parts.append(f"<details><summary>{self.esc(summary)}</summary>")
            build()
            self.parts.append("</details>")
        else:
            self.parts.append(f"**{summary}**\n")
            build()

    def render(self, title: str) -> str:
        if self.fmt == "html":
            body = "\n".join(self.parts)
            return (f'<!doctype html>\n<html lang="en"><head><meta charset="utf-8">'
                    f'<meta name="viewport" content="width=device-width, initial-scale=1">'
                    f"<title>{html.escape(title)}</title><style>{_CSS}</style></head>\n"
                    f"<body>\n<h1>{html.escape(title)}</h1>\n{body}\n</body></html>\n")
        return f"# {title}\n\n" + "\n".join(self.parts)


# ----------------------------------------------------------------------------------------------
# run report
# ----------------------------------------------------------------------------------------------
def _matrix_table(doc: _Doc, agents: Sequence[str], mat: Sequence[Sequence[float]], scale: float) -> None:
    from formation_env.bench import _short

    labels = [_short(a) for a in agents]
    rows = [[labels[i]] + ["" if i == j else f"{scale * float(v):.1f}" for j, v in enumerate(row)]
            for i, row in enumerate(mat)]
    doc.table([""] + labels, rows, [False] + [True] * len(labels))


def _inside(folder: Path, name: Any, key: str) -> Path:
    """``folder / name`` if it names a file inside ``folder`` (after resolving links and ``..``).

    Raises:
        ConfigError: ``run.json`` names a path outside the run folder (or not a string): a report must
            never read, and so leak, files that the folder's owner did not put there.
    """
    if not isinstance(name, str) or not name:
        raise ConfigError(f"run.json files.{key} must be a file name inside the run folder, got {name!r}")
    root = folder.resolve()
    path = (folder / name).resolve()
    if not path.is_relative_to(root):
        raise ConfigError(f"run.json files.{key} = {name!r} points outside the run folder {str(root)!r}; "
                          "a report reads only files inside the folder")
    return path


def _run_report(doc: _Doc, folder: Path, manifest: Mapping[str, Any]) -> str:
    files = manifest.get("files", {})
    if not isinstance(files, Mapping):
        raise ConfigError(f"run.json 'files' must be a mapping of names to files, got {type(files).__name__}")
    names, files = dict(files), {k: _inside(folder, v, k) for k, v in files.items()}
    try:
        m = json.loads(files.get("metrics", folder / "metrics.json").read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"run folder {str(folder)!r}: cannot read metrics.json ({exc})") from None
    title = f"formation_env run: {m.get('scenario')} · {manifest.get('policy')} · seed {manifest.get('seed')}"
    ov = manifest.get("overrides") or {}
    doc.para(f"Folder {folder.resolve()} · created {manifest.get('created', '?')} · report generated "
             f"{time.strftime('%Y-%m-%d %H:%M:%S')}", "meta")
    doc.para(f"Scenario overrides: {json.dumps(ov) if ov else 'none'}. Policies: "
             + ", ".join(f"{a}: {p}" for a, p in (m.get("policies") or {}).items()))
    doc.heading("Metrics")
    rows = [
        ("MDE (RMS Δl, mean over pairs)", _fmt(1000 * m["mde"]), "mm"),
        ("MDE² (mean square)", _fmt(1e6 * m["mde_sq"]), "mm²"),
        ("MAX (max |Δl| over pairs and time)", _fmt(1000 * m["max"]), "mm"),
        ("collisions (robot / obstacle)", f"{m['collisions']} ({m['robot_collisions']} / {m['obstacle_collisions']})",
         ""),
        ("minimum clearance", _fmt(m["min_clearance"], 3), "m"),
        ("goal reached", _fmt(m["goal_reached"]), ""),
        ("time to goal", _fmt(m.get("time_to_goal")), "s"),
        ("episode time / steps", f"{_fmt(m['episode_time'])} / {m['steps']}", "s / -"),
        ("wall time", _fmt(m.get("wall_s"), 2), "s"),
    ]
    doc.table(["quantity", "value", "unit"], rows, [False, True, False])
    rets = m.get("returns") or {}
    if rets:
        doc.table(["agent", "return"], [(a, f"{float(v):.4f}") for a, v in rets.items()], [False, True])
    agents = list(rets) or [f"robot_{i}" for i in range(len(m.get("mde_matrix", [])))]
    if m.get("mde_matrix"):
        doc.heading("Per-pair errors", 3)
        doc.para("MDE_ij [mm] (RMS of Δl_ij over time):")
        _matrix_table(doc, agents, m["mde_matrix"], 1000.0)
        doc.para("MAX_ij [mm] (max |Δl_ij| over time):")
        _matrix_table(doc, agents, m["max_matrix"], 1000.0)
    events = m.get("events") or []
    doc.heading("Events")
    if events:
        doc.table(["time [s]", "agent", "event"], [(_fmt(float(t)), a, txt) for t, a, txt in events],
                  [True, False, False])
    else:
        doc.para("No events (formation changes) in this episode.")
    doc.heading("Figures")
    if "trajectories" in files:
        doc.media(files["trajectories"], "Trajectories: true (solid) and estimated (dashed); circles mark "
                                                  "starts, squares ends.")
    if "video" in files:
        doc.media(files["video"], "Episode animation.")
    if "log" in files:
        doc.heading("Per-step log")
        doc.link(files["log"], f"{names['log']}: one row per step and agent (poses, estimates, commands, "
                                        "sonar ranges, policy status and mode)")
    return title


# ----------------------------------------------------------------------------------------------
# bench report
# ----------------------------------------------------------------------------------------------
def _bench_report(doc: _Doc, folder: Path, manifest: Mapping[str, Any]) -> str:
    from formation_env.bench import (
        RESULT_COLUMNS,
        figure_stems,
        figures_current,
        load_bench,
        summarise,
        write_bench_figures,
    )

    manifest, records = load_bench(folder)
    title = "formation_env benchmark"
    n_cells = len(manifest.get("cells", []))
    doc.para(f"Folder {folder.resolve()} · updated {manifest.get('updated', '?')} · report generated "
             f"{time.strftime('%Y-%m-%d %H:%M:%S')}", "meta")
    ov = manifest.get("overrides") or {}
    doc.table(["grid", ""], [
        ("scenarios", ", ".join(manifest.get("scenarios", []))),
        ("policies", ", ".join(manifest.get("policies", []))),
        ("seeds", ", ".join(str(s) for s in manifest.get("seeds", []))),
        ("scenario overrides", json.dumps(ov) if ov else "none"),
        ("leader policy", manifest.get("leader_policy") or "scenario default"),
        ("cells finished", f"{len(records)} of {n_cells}"),
    ])
    if not records:
        doc.para("No finished cells yet.")
        return title
    summary = summarise(records)
    doc.heading("Summary")
    doc.para("MDE: RMS of Δl_ij = nominal - actual distance over time, mean over robot pairs; MAX: largest |Δl_ij| "
             "over time and pairs (Recker et al. 2020, Eq. 25-26). Mean ± sample standard deviation over seeds.")
    rows = [(r["scenario"], r["policy"], r["episodes"], _pm(r["mde_mm_mean"], r["mde_mm_std"]),
             _pm(r["max_mm_mean"], r["max_mm_std"]), f"{r['collisions_mean']:.2f}",
             "-" if r["goal_rate"] is None else f"{100 * r['goal_rate']:.0f}%", f"{100 * r['success_rate']:.0f}%",
             f"{r['wall_s_mean']:.2f}") for r in summary]
    doc.table(["scenario", "policy", "episodes", "MDE [mm]", "MAX [mm]", "collisions / ep.", "goal", "success",
               "wall [s]"], rows, [False, False, True, True, True, True, True, True, True])
    figs = folder / "figures"
    scenarios = list(dict.fromkeys(r["scenario"] for r in records))
    stems = figure_stems(scenarios)
    expected = [figs / "summary_heatmap.png"] + [figs / f"{k}_{stems[s]}.png" for s in scenarios
                                                 for k in ("matrix", "boxplot")]
    if not (figures_current(figs, records) and all(p.is_file() for p in expected)):
        write_bench_figures(records, figs)  # missing, or drawn from other cells (an earlier bench here)
    doc.heading("Figures")
    doc.media(figs / "summary_heatmap.png", "Mean MDE and MAX [mm] per scenario and policy.")
    for s in scenarios:
        doc.heading(s, 3)
        doc.media(figs / f"matrix_{stems[s]}.png", f"{s}: per-pair MDE_ij and MAX_ij [mm], mean over seeds "
                                                   "(rows and columns: robots, L = leader).")
        doc.media(figs / f"boxplot_{stems[s]}.png", f"{s}: distribution of Δl_ij over time and pairs (pooled "
                                                    "over seeds) and of the per-episode MDE.")
    cols = [c for c in RESULT_COLUMNS if c != "key"]

    def cells() -> None:
        doc.table(cols, [[_fmt(r.get(c), 2) for c in cols] for r in records],
                  [c not in ("scenario", "policy", "leader_policy") for c in cols])

    doc.heading("Cells")
    doc.details(f"{len(records)} finished cells (one episode each)", cells)
    for name in ("results.csv", "results.parquet", "summary.csv", "summary.md"):
        if (folder / name).is_file():
            doc.link(folder / name, name)
    return title


# ----------------------------------------------------------------------------------------------
# entry points
# ----------------------------------------------------------------------------------------------
def _manifest(folder: Path) -> dict[str, Any]:
    for name in ("bench.json", "run.json"):
        p = folder / name
        if p.is_file():
            try:
                data = json.loads(p.read_text(encoding="utf-8"))
            except ValueError as exc:
                raise ConfigError(f"{str(p)!r} is not valid JSON: {exc}") from None
            if isinstance(data, dict):
                return data
    raise ConfigError(f"{str(folder)!r} is not a run or bench folder (no run.json or bench.json)")


def render_report(folder: str | Path, fmt: str = "html", base: str | Path | None = None, embed: bool = True) -> str:
    """The report text of a run or bench folder.

    Args:
        folder: the folder. fmt: ``html`` or ``md``.
        base: folder that relative links are relative to (default ``folder``).
        embed: HTML only: embed images and videos as data URIs.
    """
    folder = Path(folder)
    if fmt not in REPORT_FORMATS:
        raise ConfigError(f"report format must be one of {list(REPORT_FORMATS)}, got {fmt!r}")
    if not folder.is_dir():
        raise ConfigError(f"report folder {str(folder)!r} does not exist")
    manifest = _manifest(folder)
    doc = _Doc(fmt, Path(base) if base is not None else folder, embed)
    title = _bench_report(doc, folder, manifest) if manifest.get("kind") == "bench" else _run_report(doc, folder,
                                                                                                      manifest)
    return doc.render(title)


def write_report(folder: str | Path, fmt: str = "html", out: str | Path | None = None, embed: bool = True) -> Path:
    """Write the report of ``folder`` (default ``folder/report.html`` or ``report.md``), atomically.

    Returns:
        The report path.

    Raises:
        ConfigError: not a run/bench folder, bad format, unwritable target.
    """
    from formation_env.bench import atomic_write_text

    folder = Path(folder)
    target = Path(out) if out is not None else folder / f"report.{fmt}"
    text = render_report(folder, fmt, base=target.parent, embed=embed)
    try:
        return atomic_write_text(target, text)
    except OSError as exc:
        raise ConfigError(f"cannot write report {str(target)!r}: {exc.strerror or exc}") from None
