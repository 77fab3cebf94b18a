"""The results page: one ``index.html`` per results folder, opened from the file system.

``write_index(results_dir)`` reads ``metrics.json`` (and ``claims.json`` when present) and
writes ``results_dir/index.html`` with

* the claims table (``claims.json``: ``{"claims": [{"id", "claim", "figures", "threshold",
  "verdict"}, ...]}``), when that file exists;
* the summary table of ``metrics.json`` (mean and range over trials per strategy and
  trajectory) and the held-out nMSE of each learned map;
* every PNG figure in the folder, each strategy's diagram (``diagrams/*.svg``) and a link
  to each replay (``replays/*.html``).

All links are relative to the folder, so the page works without a server wherever the
folder is copied.
"""

from __future__ import annotations

import html
import json
import math
import re
from pathlib import Path

from drake_tactile.artifacts import atomic_write_text


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _href(path: Path, root: Path) -> str:
    """A relative URL from ``root`` to ``path`` (POSIX separators, percent-escaped)."""
    from urllib.parse import quote

    return quote(path.relative_to(root).as_posix())


def _natural(path: Path):
    """Sort key: the name with its numbers compared as numbers (traj0.9 before traj0.95)."""
    return [float(t) if t[:1].isdigit() else t for t in re.split(r"(\d+(?:\.\d+)?)", path.name)]


def _fmt(x, scale: float = 1.0, spec: str = ".3g") -> str:
    """``x * scale`` formatted; "n/a" for a missing or non-finite number (a run whose
    figure could not be computed still gets its page)."""
    if x is None:
        return "&ndash;"
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "n/a"
    return format(x * scale, spec)


def _fmt_list(values, spec: str = ".2e") -> str:
    """A list of numbers, each :func:`_fmt` (a missing list: "n/a")."""
    if not isinstance(values, (list, tuple)):
        return "n/a"
    return ", ".join(_fmt(v, 1.0, spec) for v in values)


def _stat(cell, scale: float = 1.0, spec: str = ".3g") -> str:
    """``mean (min..max)`` of a summary cell ``{"mean", "min", "max"}``."""
    if cell is None:
        return "&ndash;"
    if cell["min"] == cell["max"]:
        return _fmt(cell["mean"], scale, spec)
    return (f"{_fmt(cell['mean'], scale, spec)} <span class=range>({_fmt(cell['min'], scale, '.2g')}"
            f"&ndash;{_fmt(cell['max'], scale, '.2g')})</span>")


def _mean(cell, spec: str = ".3g") -> str:
    return "&ndash;" if cell is None else _fmt(cell["mean"], 1.0, spec)


def summary_rows(metrics: dict) -> str:
    """The summary table: per (strategy, trajectory) the mean over trials and, for the
    tracking and mass figures, the range over trials; torque RMSE against the oracle and
    the cost per step as means."""
    head = ("<tr><th>strategy</th><th>trajectory</th><th>trials</th><th>hand RMSE [mm]</th>"
            "<th>last 2000 steps</th><th>mass nMSE</th><th>first 2000</th><th>last 2000</th>"
            "<th>&tau; &minus; oracle [N m]</th><th>&micro;s/step</th></tr>")
    rows = []
    for r in metrics.get("summary", []):
        rows.append(
            f"<tr><td>{_e(r['strategy'])}</td><td>{_e(format(r['trajectory'], 'g'))}</td><td>{r['trials']}</td>"
            f"<td>{_stat(r['ee_tracking_rmse_m'], 1e3)}</td><td>{_stat(r['ee_tracking_rmse_last2000_m'], 1e3)}</td>"
            f"<td>{_stat(r['mass_nmse'])}</td><td>{_stat(r['mass_nmse_first2000'])}</td>"
            f"<td>{_stat(r['mass_nmse_last2000'])}</td><td>{_mean(r['torque_rmse_vs_oracle'])}</td>"
            f"<td>{_mean(r['us_per_step'], '.0f')}</td></tr>")
    return f"<div class=scroll><table id=summary>{head}{''.join(rows)}</table></div>"


def regression_rows(metrics: dict) -> str:
    reg = metrics.get("regression") or {}
    if not reg:
        return ""
    rows = []
    for name, r in reg.items():
        own = r.get("nmse_own_trajectories")
        rows.append(f"<tr><td>{_e(name)}</td><td>{_fmt_list(r.get('nmse'))}</td>"
                    f"<td>{_fmt_list(own) if own else '&ndash;'}</td>"
                    f"<td>{_e(', '.join(str(v) for v in r.get('receptive_fields') or []))}</td>"
                    f"<td>{_fmt(r.get('train_seconds'), 1.0, '.1f')}</td></tr>")
    return ("<h2>Learned maps</h2><table id=regression><tr><th>map</th><th>held-out nMSE per output</th>"
            "<th>on the task's own trajectories</th><th>receptive fields</th><th>training [s]</th></tr>"
            + "".join(rows) + "</table>")


def _number(v) -> str:
    if isinstance(v, bool) or v is None:
        return str(v)
    if isinstance(v, float):
        return format(v, ".3g")
    return str(v)


def _scalar(v) -> bool:
    return not isinstance(v, (dict, list, tuple))


def value_lines(v, prefix: str = "") -> list[str]:
    """A nested JSON value as text lines: a dict of scalars on one line (``k v, ...``),
    deeper dicts as ``key / subkey: ...`` lines, list items one per line, floats to 3
    significant digits; a bare ``None``: no lines."""
    head = f"{prefix}: " if prefix else ""
    if v is None and not prefix:
        return []
    if isinstance(v, dict):
        if all(_scalar(x) for x in v.values()):
            return [head + ", ".join(f"{k} {_number(x)}" for k, x in v.items())] if v else []
        out = []
        for k, x in v.items():
            out += value_lines(x, f"{prefix} / {k}" if prefix else str(k))
        return out
    if isinstance(v, (list, tuple)):
        if all(_scalar(x) for x in v):
            return [head + "[" + ", ".join(_number(x) for x in v) + "]"]
        out = []
        for x in v:
            out += value_lines(x, prefix)
        return out
    return [head + _number(v)]


def _threshold_lines(t) -> list[str]:
    """``name = value unit`` per threshold of ``{name: {value, unit, rationale}}``; other
    shapes as :func:`value_lines`."""
    if isinstance(t, dict) and t and all(isinstance(x, dict) and "value" in x for x in t.values()):
        return [f"{k} = {_number(x['value'])} {x.get('unit', '')}".rstrip() for k, x in t.items()]
    return value_lines(t) if t not in (None, "") else []


def claims_rows(claims: dict) -> str:
    """The claims table. An entry's figures are its ``figures`` (or ``measured``) value,
    its thresholds ``threshold`` (or ``thresholds``); a ``summary`` heads the claim's text
    and a ``reason`` follows the verdict. The verdict cell's class is the verdict
    lower-cased with non-letters dropped (``pass``, ``fail``, ``notmeasured``, ...)."""
    entries = claims.get("claims") if isinstance(claims, dict) else None
    if not isinstance(entries, list):
        raise ValueError('claims.json: expected {"claims": [...]}')
    rows = []
    for c in entries:
        verdict = str(c.get("verdict", ""))
        css = "".join(ch for ch in verdict.lower() if ch.isalpha())
        figures = c.get("figures", c.get("measured"))
        threshold = c.get("threshold", c.get("thresholds"))
        claim = _e(c.get("claim", ""))
        if c.get("summary"):
            claim = f"<b>{_e(c['summary'])}</b><br><span class=range>{claim}</span>"
        reason = f"<br><span class=range>{_e(c['reason'])}</span>" if c.get("reason") else ""
        rows.append(f"<tr><td>{_e(c.get('id', ''))}</td><td>{claim}</td>"
                    f"<td class=figures>{'<br>'.join(_e(x) for x in value_lines(figures)) or '&ndash;'}</td>"
                    f"<td>{'<br>'.join(_e(x) for x in _threshold_lines(threshold)) or '&ndash;'}</td>"
                    f"<td class=\"verdict {_e(css)}\">{_e(verdict)}{reason}</td></tr>")
    return ("<table id=claims><tr><th>id</th><th>claim</th><th>figures</th><th>threshold</th><th>verdict</th></tr>"
            + "".join(rows) + "</table>")


_STYLE = """
body { font: 14px/1.45 sans-serif; margin: 20px auto; max-width: 1200px; color: #222; padding: 0 12px; }
table { border-collapse: collapse; margin: 8px 0 20px; }
th, td { border: 1px solid #ccc; padding: 3px 8px; text-align: left; vertical-align: top; }
#summary { font-size: 13px; }
#summary td { white-space: nowrap; }
.scroll { overflow-x: auto; }
th { background: #f0f0f0; }
td .range, .range { color: #777; font-size: 12px; }
.verdict.pass { background: #dff3df; }
.verdict.fail { background: #f8dcdc; }
.verdict.notmeasured { background: #f6f0d8; }
td.figures { font-size: 12px; font-family: monospace; }
figure { display: inline-block; margin: 6px; vertical-align: top; max-width: 100%; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 12px; color: #555; }
.meta { color: #555; }
"""


def write_index(results_dir) -> Path:
    """Writes ``results_dir/index.html`` (see the module docstring) and returns its path.

    Raises ``FileNotFoundError`` without ``metrics.json`` and ``ValueError`` for a
    ``claims.json`` that is not ``{"claims": [...]}``."""
    root = Path(results_dir).resolve()
    metrics_path = root / "metrics.json"
    if not metrics_path.is_file():
        raise FileNotFoundError(f"no metrics.json in {root}")
    metrics = json.loads(metrics_path.read_text())
    task = metrics.get("task", root.name)
    parts = [f"<h1>drake_tactile: {_e(task)}</h1>"]
    timing = metrics.get("timing_s") or {}
    versions = metrics.get("versions") or {}
    meta = [f"config hash {_e(metrics.get('config_hash', '?'))}"]
    meta += [f"{_e(k)} {_e(v)}" for k, v in versions.items()]
    if timing.get("total") is not None:
        meta.append(f"run time {timing['total']:.0f} s")
    parts.append(f"<p class=meta>{' &middot; '.join(meta)} &middot; <a href=\"metrics.json\">metrics.json</a>"
                 + (" &middot; <a href=\"config.yaml\">config.yaml</a>" if (root / "config.yaml").is_file() else "")
                 + "</p>")
    claims_path = root / "claims.json"
    if claims_path.is_file():
        parts.append("<h2>Claims</h2>" + claims_rows(json.loads(claims_path.read_text())))
    parts.append("<h2>Summary</h2><p class=meta>Mean over trials (range in brackets) per strategy and "
                 "test trajectory.</p>" + summary_rows(metrics))
    parts.append(regression_rows(metrics))
    figures = sorted(root.glob("*.png"), key=_natural)
    if figures:
        parts.append("<h2>Figures</h2>" + "".join(
            f"<figure><a href=\"{_href(p, root)}\"><img src=\"{_href(p, root)}\" alt=\"{_e(p.stem)}\"></a>"
            f"<figcaption>{_e(p.name)}</figcaption></figure>" for p in figures))
    replays = sorted((root / "replays").glob("*.html"), key=_natural)
    if replays:
        parts.append("<h2>Replays</h2><p class=meta>3-D animations of single trials (Meshcat; drag to turn, "
                     "scroll to zoom; the controls menu plays and pauses).</p><ul id=replays>" + "".join(
                         f"<li><a href=\"{_href(p, root)}\">{_e(p.stem)}</a></li>" for p in replays) + "</ul>")
    diagrams = sorted((root / "diagrams").glob("*.svg"), key=_natural)
    if diagrams:
        parts.append("<h2>Diagrams</h2>" + "".join(
            f"<figure><a href=\"{_href(p, root)}\"><img src=\"{_href(p, root)}\" alt=\"{_e(p.stem)}\"></a>"
            f"<figcaption>{_e(p.stem)}</figcaption></figure>" for p in diagrams))
    page = ("<!DOCTYPE html>\n<html><head><meta charset=utf-8>"
            f"<title>drake_tactile: {_e(task)}</title><style>{_STYLE}</style></head><body>\n"
            + "\n".join(p for p in parts if p) + "\n</body></html>\n")
    return atomic_write_text(root / "index.html", page)
