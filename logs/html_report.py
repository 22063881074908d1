"""The report as one self-contained HTML page a reviewer opens from CI artefacts: the
Table 5.3 comparison (with the seed's values where a column matches), flags for
degraded recordings and collisions, the verdicts of a scenario run, per-target DRI,
every plot embedded (PNG as data URIs: no file beside it is needed), and each flight's
run metadata. No script but one line that counts the pictures the browser decoded
(the page's title says so), for headless checks."""
from __future__ import annotations

import base64
import html
from datetime import datetime, timezone
from pathlib import Path
from typing import Sequence

from planner.outfile import write_text

from .report import (FlightSummary, _columns, format_collisions, format_degraded, format_failed, no_dri_reason,
                     table_rows)

STYLE = """
body{font-family:system-ui,sans-serif;margin:24px;color:#222;max-width:1500px}
h1{font-size:1.5em}h2{font-size:1.15em;margin-top:1.6em;border-bottom:1px solid #ccc}
table{border-collapse:collapse;font-size:0.9em;margin:0.5em 0}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}th{background:#f3f3f3}
td:first-child,th:first-child{text-align:left}.best{font-weight:bold;background:#e8f5e9}
.seed{color:#777;font-size:0.85em}.flag{color:#b00020;font-weight:bold}.ok{color:#1b5e20}
.fail{color:#b00020;font-weight:bold}
.badge{background:#b00020;color:#fff;border-radius:3px;padding:0 4px;font-size:0.8em}td.failed{color:#999}img{max-width:100%;border:1px solid #ddd;margin:6px 0}
pre{background:#f7f7f7;padding:8px;overflow-x:auto}
figure{display:inline-block;width:48%;vertical-align:top;margin:0 1% 8px 0}figcaption{font-size:0.8em;color:#666}
"""
COUNT_SCRIPT = ("window.addEventListener('load',()=>{const i=[...document.images];"
                "document.title='plots '+i.filter(x=>x.complete&&x.naturalWidth>0).length+'/'+i.length})")


def _e(value) -> str:
    return html.escape(str(value))


def _image(path: Path) -> str:
    data = base64.b64encode(Path(path).read_bytes()).decode()
    return f'<figure><img alt="{_e(Path(path).name)}" src="data:image/png;base64,{data}"><figcaption>' \
           f'{_e(Path(path).name)}</figcaption></figure>'


def _table53(summaries: Sequence[FlightSummary], seed_reference: dict | None) -> str:
    cols = _columns(summaries)
    head = "".join(f"<th>{_e(s.label)}" + (f" <span class=badge>{_e(s.status.upper())}</span>" if s.failed else "")
                   + f"<br><span class=seed>{_e(s.group)}</span></th>" for s in cols)
    rows = []
    for row in table_rows(summaries, seed_reference):
        cells = "".join(
            f"<td class={'best' if c['best'] else 'failed' if c['failed'] else ''}>{_e(c['text'])}"
            + (f" <span class=seed>(seed {_e(c['seed_text'])})</span>" if c["seed_text"] else "") + "</td>"
            for c in row["cells"])
        rows.append(f"<tr><td>{_e(row['title'])}</td>{cells}</tr>")
    return f"<table><tr><th>measure</th>{head}</tr>{''.join(rows)}</table>"


def _targets(summaries: Sequence[FlightSummary]) -> str:
    cols = [s for s in _columns(summaries) if s.dri]
    if not cols:
        return f"<p>{_e(no_dri_reason(summaries))}.</p>"
    names = list(dict.fromkeys(r.target.name for s in cols for r in s.dri))
    head = "".join(f"<th>{_e(s.column_key)}</th>" for s in cols)
    rows = []
    for name in names:
        cells = []
        for s in cols:
            r = next((r for r in s.dri if r.target.name == name), None)
            cells.append("<td>n/a</td>" if r is None else
                         f"<td>{r.box_px[0]:.0f}×{r.box_px[1]:.0f} px, {_e(r.dri_class)}</td>")
        occlusion = next((r.target.occlusion for s in cols for r in s.dri if r.target.name == name), "")
        rows.append(f"<tr><td>{_e(name)}</td><td>{_e(occlusion)}</td>{''.join(cells)}</tr>")
    return f"<table><tr><th>target</th><th>occlusion</th>{head}</tr>{''.join(rows)}</table>"


def _verdicts(verdicts) -> str:
    if not verdicts:
        return ""
    items = []
    for label, status, checks in verdicts:
        lines = "".join(f"<li class={'ok' if ok else 'fail'}>{'ok' if ok else 'FAIL'} {_e(c)}: {_e(d)}</li>"
                        for c, ok, d in checks)
        items.append(f"<li><b>{_e(label)}</b> {_e(status)}<ul>{lines}</ul></li>")
    return f"<h2>Verdicts</h2><ul>{''.join(items)}</ul>"


def _metadata(summaries: Sequence[FlightSummary]) -> str:
    keys = ("mission_name", "algorithm", "backend", "autopilot", "vehicle_profile", "speedup", "started_utc",
            "flighttest_version", "mavsdk_version")
    rows = []
    for s in _columns(summaries):
        flight = s.flight
        outcome = s.outcome or {}
        rows.append("<tr><td>" + _e(s.path.name) + "</td>" + "".join(f"<td>{_e(flight.get(k, ''))}</td>" for k in keys)
                    + f"<td>{_e(s.status_text or s.status)}</td></tr>")
    head = "".join(f"<th>{_e(k)}</th>" for k in (*keys, "outcome"))
    return f"<table><tr><th>recording</th>{head}</tr>{''.join(rows)}</table>"


def write_html(summaries: Sequence[FlightSummary], path: str | Path, *, images: Sequence[Path] = (),
               seed_reference: dict | None = None, title: str = "Flight report",
               verdicts: Sequence[tuple[str, str, Sequence[tuple[str, bool, str]]]] = (),
               preface: str = "") -> Path:
    """Write the page to `path`. `images`: PNGs to embed (the report's plots, a plan
    figure); `verdicts`: (flight, status, [(criterion, passed, detail)]) of a scenario run;
    `preface`: text shown first as it is (an operation's sortie table and totals)."""
    flags = (format_failed(list(summaries)) + format_degraded(list(summaries))
             + format_collisions(list(summaries))).strip()
    warnings = [f"{s.label}: {w}" for s in summaries for w in s.warnings]
    body = [
        f"<h1>{_e(title)}</h1>",
        f"<p>{len(summaries)} flight(s); written {datetime.now(timezone.utc).isoformat(timespec='seconds')}.</p>",
        f"<pre class=flag>{_e(flags)}</pre>" if flags else "",
        f"<h2>Operation</h2><pre>{_e(preface)}</pre>" if preface else "",
        _verdicts(verdicts),
        "<h2>Table 5.3 comparison</h2>", _table53(summaries, seed_reference),
        "<p class=seed>Bold: best in its FOV group, of the flights that completed (grey: a flight that did not)." + (" (seed …): the seed's Table 5.3 value." if seed_reference
                                                       else "")
        + (" n/k: sortie n of a flight flown in k sorties, each on a charged battery, never ranked; its planned "
           "coverage is the whole flight's." if any(s.part for s in summaries) else "") + "</p>",
        "<h2>Ground targets (DRI)</h2>", _targets(summaries),
        "<h2>Plots</h2>", "".join(_image(p) for p in images if Path(p).suffix == ".png" and Path(p).is_file()),
        "<h2>Flights</h2>", _metadata(summaries),
        ("<h2>Warnings</h2><ul>" + "".join(f"<li>{_e(w)}</li>" for w in warnings) + "</ul>") if warnings else "",
    ]
    page = (f"<!doctype html><html lang=en><head><meta charset=utf-8><title>{_e(title)}</title>"
            f"<style>{STYLE}</style><script>{COUNT_SCRIPT}</script></head><body>{''.join(body)}</body></html>")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, page)   # whole or not at all
