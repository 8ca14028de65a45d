"""The leaderboard as one static HTML file (no server; sortable columns; provenance on hover) and
as a Markdown table."""

from __future__ import annotations

import html
import json
from pathlib import Path

_SCRIPT = """
document.querySelectorAll('th[data-key]').forEach(function (th) {
  th.addEventListener('click', function () {
    var table = th.closest('table'), body = table.tBodies[0], idx = th.cellIndex;
    var asc = th.dataset.order !== 'asc';
    table.querySelectorAll('th').forEach(function (h) { delete h.dataset.order; });
    th.dataset.order = asc ? 'asc' : 'desc';
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = a.cells[idx].dataset.value, y = b.cells[idx].dataset.value;
      var nx = parseFloat(x), ny = parseFloat(y);
      var c = (isNaN(nx) || isNaN(ny)) ? String(x).localeCompare(String(y)) : nx - ny;
      return asc ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""


def ranked(rows: list[dict], primary: str) -> list[dict]:
    """Rows best first by ``primary`` (higher is better; rows without it last)."""
    return sorted(rows, key=lambda r: (primary not in r["metrics"], -float(r["metrics"].get(primary, 0.0)), r["id"]))


def metric_keys(rows: list[dict]) -> list[str]:
    """Every metric any row has, sorted."""
    return sorted({k for r in rows for k in r["metrics"]})


def markdown(rows: list[dict], primary: str, suite_version: str) -> str:
    """The ranked table in Markdown."""
    keys = metric_keys(rows)
    lines = [f"Suite {suite_version}; ranked by {primary} (higher is better).", "",
             "| rank | id | name | " + " | ".join(keys) + " |", "|---:|---:|---|" + "---:|" * len(keys)]
    for n, r in enumerate(ranked(rows, primary), 1):
        cells = [f"{r['metrics'][k]:.3f}" if k in r["metrics"] else "-" for k in keys]
        name = r["name"] + (" (baseline)" if r["baseline"] else "")
        lines.append(f"| {n} | {r['id']} | {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_page(rows: list[dict], primary: str, suite_version: str, path: str | Path) -> Path:
    """Write the HTML page (atomically); returns its path."""
    keys = metric_keys(rows)
    head = "".join(f'<th data-key="{html.escape(k)}">{html.escape(k)}</th>' for k in ["rank", "name", *keys])
    body = []
    for n, r in enumerate(ranked(rows, primary), 1):
        prov = {k: r.get(k) for k in ("id", "sha256", "architecture", "input_size", "code_version", "profile",
                                  "suite_version", "created")}
        title = html.escape(json.dumps(prov, indent=1), quote=True)
        cells = [f'<td data-value="{n}">{n}</td>',
                 f'<td data-value="{html.escape(r["name"])}" title="{title}">{html.escape(r["name"])}'
                 f'{" <em>baseline</em>" if r["baseline"] else ""}</td>']
        for k in keys:
            v = r["metrics"].get(k)
            cells.append(f'<td data-value="{v if v is not None else ""}">{"-" if v is None else f"{v:.3f}"}</td>')
        body.append(f'<tr data-id="{r["id"]}">' + "".join(cells) + "</tr>")
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>crl-bench leaderboard</title>"
            "<style>body{font-family:sans-serif}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:3px 8px}th{cursor:pointer;background:#eee}td{text-align:right}td:nth-child(2){text-align:left}"
            "</style></head><body>"
            f"<h1>crl-bench leaderboard</h1><p id='suite'>Suite <b>{html.escape(suite_version)}</b>; ranked by "
            f"{html.escape(primary)}; click a header to sort, hover a name for its provenance.</p>"
            f"<table id='board'><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
            f"<script>{_SCRIPT}</script></body></html>\n")
    from crl_bench.checkpoint import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, page.encode())
    return path
