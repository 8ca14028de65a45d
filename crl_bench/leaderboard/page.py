"""The leaderboard as one static HTML file (no server; the suite version in the header; sortable
columns; each row's provenance on hover and on click) and as the same table in Markdown.

Both are built from :func:`table`, so the HTML table and the Markdown table have the same columns,
rows and cell texts (``tests/leaderboard/test_page_browser.py`` compares them in a real browser).
"""

from __future__ import annotations

import html
import json
import re
from pathlib import Path

from crl_bench.bootstrap import mean_se

PROVENANCE = ("id", "name", "sha256", "architecture", "input_size", "code_version", "profile", "suite_version",
              "created", "baseline")
"""A row's provenance: what the page shows on hover (a name's tooltip) and on click (below the table)."""

_SCRIPT = """
var board = document.getElementById('board');
board.querySelectorAll('th[data-key]').forEach(function (th) {
  th.addEventListener('click', function () {
    var body = board.tBodies[0], idx = th.cellIndex;
    var asc = th.dataset.order !== 'asc';
    board.querySelectorAll('th').forEach(function (h) { delete h.dataset.order; });
    th.dataset.order = asc ? 'asc' : 'desc';
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = a.cells[idx].dataset.value, y = b.cells[idx].dataset.value;
      if (x === '' || y === '') { return (x === '') - (y === ''); }  // missing values last, either way
      var nx = Number(x), ny = Number(y);
      var c = (isNaN(nx) || isNaN(ny)) ? x.localeCompare(y) : nx - ny;
      return asc ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
board.tBodies[0].addEventListener('click', function (e) {
  var tr = e.target.closest('tr');
  if (!tr) { return; }
  var prov = JSON.parse(tr.dataset.provenance), lines = [];
  Object.keys(prov).forEach(function (k) { lines.push(k + ': ' + prov[k]); });
  document.getElementById('provenance').textContent = lines.join('\\n');
  board.querySelectorAll('tr.selected').forEach(function (r) { r.classList.remove('selected'); });
  tr.classList.add('selected');
});
"""

_STYLE = ("body{font-family:sans-serif;margin:1.5em}table{border-collapse:collapse}"
          "td,th{border:1px solid #ccc;padding:3px 8px}th{cursor:pointer;background:#eee;user-select:none}"
          "th[data-order=asc]::after{content:' \\25B2'}th[data-order=desc]::after{content:' \\25BC'}"
          "td{text-align:right}td:nth-child(3){text-align:left}tbody tr{cursor:pointer}"
          "tr.selected{background:#ffd}#provenance{background:#f6f6f6;padding:.5em;min-height:1em}")


def ranked(rows: list[dict], primary: str) -> list[dict]:
    """Rows best first by ``primary`` (higher is better; rows without it last)."""
    return sorted(rows, key=lambda r: (primary not in r["metrics"], -float(r["metrics"].get(primary, 0.0)), r["id"]))


def bounds(metrics: dict, key: str) -> tuple[float, float] | None:
    """A metric's 95% interval: its stored ``[lo, hi]`` (the probes' cluster bootstrap), else the
    mean +- 1.96 SE over seeds, else the point estimate at both ends (None where the row lacks it)."""
    v = metrics.get(key)
    if v is None:
        return None
    lohi = metrics.get("_interval95", {}).get(key)
    if lohi is not None:
        return float(lohi[0]), float(lohi[1])
    se = metrics.get("_se", {}).get(key)
    half = 1.96 * float(se) if se is not None else 0.0
    return float(v) - half, float(v) + half


def tied_ranks(rows: list[dict], primary: str) -> list[int | None]:
    """Each row's rank with ties, as Chatbot Arena ranks: 1 + the number of rows whose 95% interval
    of ``primary`` lies wholly above this row's (their lower bound above its upper bound;
    :func:`bounds`), so rows whose intervals overlap can share a rank (None: no ``primary``)."""
    b = [bounds(r["metrics"], primary) for r in rows]
    return [None if x is None else 1 + sum(1 for y in b if y is not None and y[0] > x[1]) for x in b]


UNCERTAINTY_NOTE = ("[lo, hi] is a 95% cluster-bootstrap interval (test houses resampled; imitation metrics: "
                    "their seeds too); a ± value, where a row has no interval, is the standard error over the "
                    "seeds; rows of older suite versions have point estimates only; "
                    "rank: 1 + the rows whose 95% interval of the ranked metric lies wholly above this row's "
                    "(overlapping intervals share a rank)")
"""What the page and the Markdown say about a cell's uncertainty."""


def metric_keys(rows: list[dict], columns: tuple[str, ...] | None = None) -> list[str]:
    """The metrics the table shows: ``columns`` (a suite's :attr:`~crl_bench.leaderboard.suite.Suite.shown`,
    in its order) where some row has them, else every metric any row has, sorted (the uncertainty
    entries, keys starting with ``_``, aside). The store keeps every metric either way."""
    have = {k for r in rows for k in r["metrics"] if not k.startswith("_")}
    return [k for k in columns if k in have] if columns else sorted(have)


SEED_NAME = re.compile(r"^(?P<method>.+) \((?P<profile>[^,()]+), seed (?P<seed>\d+)\)$")
"""How a baseline row of one pretraining seed is named (``crl (small, seed 0)``,
``baselines/leaderboard/submit_baselines.sh``)."""


def over_seeds(rows: list[dict]) -> list[dict]:
    """One row per method of the baseline rows that :data:`SEED_NAME` names at two or more
    pretraining seeds: each metric's mean over those seeds' encoders, its standard error across them
    (``_se``) and its 95% t interval (``_interval95``: mean +- t(0.975, n - 1) SE; the encoders
    share the test houses, so it is the spread of pretraining, not of the houses), named
    ``METHOD (PROFILE, seeds 0,1,2)``, with no id of its own."""
    from scipy.stats import t as student_t

    groups: dict[tuple[str, str], list[tuple[int, dict]]] = {}
    for r in rows:
        m = SEED_NAME.match(r["name"]) if r.get("baseline") else None
        if m:
            groups.setdefault((m["method"], m["profile"]), []).append((int(m["seed"]), r))
    out = []
    for (method, profile), members in sorted(groups.items()):
        if len(members) < 2:
            continue
        members.sort(key=lambda sr: sr[0])
        keys = set.intersection(*({k for k in r["metrics"] if not k.startswith("_")} for _, r in members))
        stats = {k: mean_se([float(r["metrics"][k]) for _, r in members]) for k in sorted(keys)}
        metrics: dict = {k: st["mean"] for k, st in stats.items()}
        metrics["_se"] = {k: st["se"] for k, st in stats.items()}
        half = float(student_t.ppf(0.975, len(members) - 1))
        metrics["_interval95"] = {k: [st["mean"] - half * st["se"], st["mean"] + half * st["se"]]
                                  for k, st in stats.items()}
        seeds = ",".join(str(sd) for sd, _ in members)
        out.append({"id": "-", "name": f"{method} ({profile}, seeds {seeds})", "baseline": True, "metrics": metrics,
                    "code_version": ", ".join(sorted({str(r.get("code_version")) for _, r in members})),
                    "profile": profile, "suite_version": members[0][1].get("suite_version")})
    return out


SEEDS_NOTE = ("each baseline method at several pretraining seeds, one row: the mean over its seeds' encoders "
              "and the 95% t interval across them (mean ± t(0.975, seeds - 1) SE; the encoders share the test "
              "houses, so it shows the spread of pretraining, their own intervals aside)")


def cell_text(metrics: dict, key: str) -> str:
    """A metric's cell: the value, with its standard error (``± se``) or 95% interval (``[lo, hi]``)
    where the row has one (``-`` where the row lacks the metric)."""
    v = metrics.get(key)
    if v is None:
        return "-"
    lohi = metrics.get("_interval95", {}).get(key)
    se = metrics.get("_se", {}).get(key)
    if lohi is not None:
        return f"{v:.3f} [{lohi[0]:.3f}, {lohi[1]:.3f}]"
    return f"{v:.3f} ± {se:.3f}" if se is not None else f"{v:.3f}"


def provenance(row: dict) -> dict:
    """The :data:`PROVENANCE` fields of a store row."""
    return {k: (bool(row.get(k)) if k == "baseline" else row.get(k)) for k in PROVENANCE}


def table(rows: list[dict], primary: str, columns: tuple[str, ...] | None = None
          ) -> tuple[list[str], list[tuple[dict, list[str], list]]]:
    """The ranked table both outputs show: the column names (``rank``, with ties: :func:`tied_ranks`;
    ``id``, ``name``, then the metrics, :func:`metric_keys`) and, best first, ``(row, cell texts,
    sort values)`` (a missing metric: ``-``, ``""``)."""
    keys = metric_keys(rows, columns)
    out = []
    order = ranked(rows, primary)
    for r, n in zip(order, tied_ranks(order, primary)):
        texts = ["-" if n is None else str(n), str(r["id"]), r["name"] + (" (baseline)" if r["baseline"] else "")]
        values: list = ["" if n is None else n, r["id"], r["name"]]
        for k in keys:
            v = r["metrics"].get(k)
            texts.append(cell_text(r["metrics"], k))
            values.append("" if v is None else float(v))
        out.append((r, texts, values))
    return ["rank", "id", "name", *keys], out


def _markdown_table(header: list[str], body) -> list[str]:
    return (["| " + " | ".join(header) + " |", "|---:|---:|---|" + "---:|" * (len(header) - 3)]
            + ["| " + " | ".join(t.replace("|", "\\|") for t in texts) + " |" for _, texts, _ in body])


def markdown(rows: list[dict], primary: str, suite_version: str, columns: tuple[str, ...] | None = None) -> str:
    """The ranked table in Markdown (the page's table), the baselines over their pretraining seeds
    (:func:`over_seeds`, where there are some), then each row's provenance."""
    header, body = table(rows, primary, columns)
    lines = [f"Suite {suite_version}; ranked by {primary} (higher is better); {UNCERTAINTY_NOTE}.", "",
             *_markdown_table(header, body)]
    seeds = over_seeds(rows)
    if seeds:
        lines += ["", f"Baselines over pretraining seeds ({SEEDS_NOTE}):", "",
                  *_markdown_table(*table(seeds, primary, columns))]
    if body:
        lines += ["", "Provenance:", "", "| id | sha256 | architecture | input | code version | profile | date |",
                  "|---:|---|---|---:|---|---|---|"]
        for p in (provenance(r) for r, _, _ in body):
            lines.append(f"| {p['id']} | `{p['sha256']}` | {p['architecture']} | {p['input_size']} | "
                         f"{p['code_version']} | {p['profile']} | {p['created']} |")
    return "\n".join(lines) + "\n"


def html_page(rows: list[dict], primary: str, suite_version: str, others: dict | None = None,
              columns: tuple[str, ...] | None = None) -> str:
    """The page as one self-contained HTML document (inline style and script, nothing fetched);
    ``others``: suite versions whose rows are on pages of their own (``<version>.html`` beside it);
    ``columns``: the metrics shown (:func:`metric_keys`)."""
    header, body = table(rows, primary, columns)
    e = html.escape
    links = ("<h2>Other suite versions</h2><ul id='others'>"
             + "".join(f"<li><a href='{e(v)}.html'>{e(v)}</a></li>" for v in others) + "</ul>") if others else ""
    head = "".join(f'<th data-key="{e(k)}">{e(k)}</th>' for k in header)
    trs = []
    for r, texts, values in body:
        prov = provenance(r)
        title = e("\n".join(f"{k}: {v}" for k, v in prov.items()), quote=True)
        cells = []
        for i, (text, value) in enumerate(zip(texts, values)):
            shown = (e(r["name"]) + " <em>(baseline)</em>") if i == 2 and r["baseline"] else e(text)
            hover = f' title="{title}"' if i == 2 else ""
            cells.append(f'<td data-value="{e(str(value), quote=True)}"{hover}>{shown}</td>')
        trs.append(f'<tr data-id="{r["id"]}" data-provenance="{e(json.dumps(prov), quote=True)}">'
                   + "".join(cells) + "</tr>")
    return ("<!doctype html><html><head><meta charset='utf-8'>"
            f"<title>crl-bench leaderboard, suite {e(suite_version)}</title><style>{_STYLE}</style></head><body>"
            f"<h1>crl-bench leaderboard: suite <span id='suite-version'>{e(suite_version)}</span></h1>"
            f"<p id='suite'>Suite <b>{e(suite_version)}</b>; ranked by <b>{e(primary)}</b> (higher is better); "
            f"{len(body)} rows; {e(UNCERTAINTY_NOTE)}. Click a header to sort; hover a name for its provenance, "
            "click a row to show it below.</p>"
            f"<table id='board'><thead><tr>{head}</tr></thead><tbody>{''.join(trs)}</tbody></table>"
            f"{_seeds_html(rows, primary, columns)}"
            "<h2>Provenance</h2><pre id='provenance'>(click a row)</pre>"
            f"{links}<script>{_SCRIPT}</script></body></html>\n")


def _seeds_html(rows: list[dict], primary: str, columns: tuple[str, ...] | None) -> str:
    """The baselines over their pretraining seeds (:func:`over_seeds`) as a second, static table."""
    seeds = over_seeds(rows)
    if not seeds:
        return ""
    e = html.escape
    header, body = table(seeds, primary, columns)
    head = "".join(f"<th>{e(k)}</th>" for k in header)
    trs = "".join("<tr>" + "".join(f"<td>{e(t)}</td>" for t in texts) + "</tr>" for _, texts, _ in body)
    return (f"<h2>Baselines over pretraining seeds</h2><p>{e(SEEDS_NOTE)}.</p>"
            f"<table id='seeds'><thead><tr>{head}</tr></thead><tbody>{trs}</tbody></table>")


def write_page(rows: list[dict], primary: str, suite_version: str, path: str | Path,
               others: dict | None = None, columns: tuple[str, ...] | None = None) -> Path:
    """Write the HTML page (atomically); returns its path."""
    from crl_bench.checkpoint import atomic_write_bytes

    path = Path(path)
    atomic_write_bytes(path, html_page(rows, primary, suite_version, others, columns).encode())
    return path
