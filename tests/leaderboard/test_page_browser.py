"""The leaderboard page in a real headless browser (Debian's ``chromium``, driven by
``chromium_cdp.py`` over the DevTools pipe; nothing mocked): it shows every row of its suite version
ranked, the same cells as the Markdown table, the suite version in its header; clicking a header
sorts the rows (checked in the DOM after each click); clicking a row shows its provenance.

Screenshots are saved as test artefacts in ``runs/test_artifacts/leaderboard_page/`` of the
repository (``$CRL_TEST_ARTIFACTS/leaderboard_page/`` when that is set): ``ranked.png`` as the page
opens, ``sorted_by_pointnav_spl.png`` after a header click, ``provenance.png`` after a row click.

Skipped only when no Chromium is installed (``scripts/setup.sh`` installs it), and under CI
(``$CI`` set) that is a failure instead: CI must run it.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
import torch
from chromium_cdp import Chromium, find_chromium
from PIL import Image

from crl_bench.checkpoint import save_encoder
from crl_bench.cli import main
from crl_bench.leaderboard import store
from crl_bench.leaderboard.suite import get_suite
from crl_bench.leaderboard.validate import check
from crl_bench.models.encoders import make_encoder
from crl_bench.probes.data import code_version

ROOT = Path(__file__).resolve().parents[2]
ARTIFACTS = Path(os.environ.get("CRL_TEST_ARTIFACTS", ROOT / "runs" / "test_artifacts")) / "leaderboard_page"
SUITE = get_suite("smoke")

ROWS = {  # name: (baseline, metrics); each column orders the rows differently, gamma lacks pointnav_spl;
    # beta's and delta's 95% intervals of the ranked metric (mean +- 1.96 SE) overlap: they share rank 1
    "alpha": (True, {"pointnav_softspl": 0.41, "pointnav_spl": 0.12, "pointnav_success": 0.50}),
    "beta": (False, {"pointnav_softspl": 0.73, "pointnav_spl": 0.05, "pointnav_success": 0.25,
                     "_se": {"pointnav_softspl": 0.05}}),
    "gamma": (False, {"pointnav_softspl": 0.18, "pointnav_success": 0.75}),
    "delta": (False, {"pointnav_softspl": 0.56, "pointnav_spl": 0.31, "pointnav_success": 0.0,
                      "_se": {"pointnav_softspl": 0.05}}),
}
ROW_TEXTS = "Array.from(document.querySelectorAll('#board tbody tr')).map(tr => Array.from(tr.cells, c => c.innerText))"


@pytest.fixture(scope="module")
def browser():
    exe = find_chromium()
    if exe is None:
        reason = "no Chromium installed: scripts/setup.sh installs Debian's (apt-get install chromium)"
        if os.environ.get("CI"):
            pytest.fail(f"CI must run the page's browser test, but {reason}")
        pytest.skip(reason)
    with Chromium(exe) as b:
        yield b


@pytest.fixture(scope="module")
def board(tmp_path_factory):
    """A store with a row per name of ``ROWS`` (real small encoders' provenance, given metrics) plus
    one row of another suite version, and the page and Markdown that ``leaderboard page`` writes."""
    tmp = tmp_path_factory.mktemp("board")
    db, version = tmp / "lb.sqlite", code_version()
    for seed, (name, (baseline, metrics)) in enumerate([*ROWS.items(), ("old", (False, {"pointnav_softspl": 1.0}))]):
        torch.manual_seed(seed)
        save_encoder(tmp / name, make_encoder("small_cnn", 64), {"method": "test"})
        sub = check(tmp / name)
        store.add(db, {"name": name, "sha256": sub.sha256, "architecture": sub.architecture,
                       "input_size": sub.input_size, "code_version": version, "profile": SUITE.profile,
                       "suite_version": SUITE.version if name != "old" else "smoke-v0", "baseline": baseline,
                       "metrics": metrics})
    assert main(["leaderboard", "page", "--suite", "smoke", "--db", str(db), "--out", str(tmp / "page")]) == 0
    rows = {r["name"]: r for r in store.rows(db, SUITE.version)}
    return {"rows": rows, "html": tmp / "page" / "index.html", "md": (tmp / "page" / "leaderboard.md").read_text()}


@pytest.fixture
def page(browser, board):
    return browser.open(board["html"].as_uri())


def order(page) -> list[str]:
    """The names of the page's rows, top to bottom, as the DOM has them now."""
    return page.evaluate("Array.from(document.querySelectorAll('#board tbody tr'), tr => tr.cells[2].innerText)"
                         ".map(t => t.replace(' (baseline)', ''))")


def by(board, key: str, descending: bool = False) -> list[str]:
    """The names sorted by one metric, rows without it last (what a header click must give)."""
    rows = board["rows"].values()
    have = sorted((r for r in rows if key in r["metrics"]), key=lambda r: r["metrics"][key], reverse=descending)
    return [r["name"] for r in have] + [r["name"] for r in rows if key not in r["metrics"]]


def markdown_rows(md: str) -> list[list[str]]:
    """The cells of the Markdown leaderboard's first table (its body rows)."""
    lines = md.split("\n\n")[1].splitlines()[2:]
    return [[c.strip() for c in line.strip().strip("|").split("|")] for line in lines]


def screenshot(page, name: str) -> Image.Image:
    """Save the artefact ``name``.png and check it is a picture of a page, not a blank."""
    image = Image.open(page.screenshot(ARTIFACTS / f"{name}.png")).convert("RGB")
    assert image.width == 1000 and image.height >= 600
    assert len(image.getcolors(1 << 20)) > 20, f"{name}.png is nearly blank"
    return image


def test_the_page_shows_every_row_ranked_the_suite_version_and_the_markdown_cells(page, board):
    assert page.evaluate("document.querySelector('h1').innerText") == f"crl-bench leaderboard: suite {SUITE.version}"
    assert order(page) == by(board, SUITE.primary, descending=True) == ["beta", "delta", "alpha", "gamma"]
    cells = page.evaluate(ROW_TEXTS)
    assert cells == markdown_rows(board["md"]) and len(cells) == len(ROWS)  # not the other suite version's row
    assert [c[0] for c in cells] == ["1", "1", "3", "4"]  # tied ranks: beta's and delta's intervals overlap
    column = page.evaluate("Array.from(document.querySelectorAll('th'), th => th.innerText)").index("pointnav_softspl")
    assert cells[0][column] == "0.730 ± 0.050" and cells[2][column] == "0.410"
    assert cells[2][2] == "alpha (baseline)" and cells[3][page.evaluate(
        "Array.from(document.querySelectorAll('th'), th => th.innerText)").index("pointnav_spl")] == "-"
    titles = page.evaluate("Array.from(document.querySelectorAll('#board tbody tr'), tr => tr.cells[2].title)")
    for name, title in zip(order(page), titles):  # the provenance on hover
        row = board["rows"][name]
        assert f"sha256: {row['sha256']}" in title and f"code_version: {row['code_version']}" in title
    screenshot(page, "ranked")


def test_clicking_a_header_sorts_the_rows(page, board):
    before = screenshot(page, "ranked")
    page.click("th[data-key='pointnav_spl']")
    assert order(page) == by(board, "pointnav_spl") == ["beta", "alpha", "delta", "gamma"]
    assert page.evaluate("document.querySelector(\"th[data-key='pointnav_spl']\").dataset.order") == "asc"
    after = screenshot(page, "sorted_by_pointnav_spl")
    assert before.tobytes() != after.tobytes()
    page.click("th[data-key='pointnav_spl']")  # again: descending, the row without the metric still last
    assert order(page) == by(board, "pointnav_spl", descending=True) == ["delta", "alpha", "beta", "gamma"]
    page.click("th[data-key='pointnav_success']")
    assert order(page) == by(board, "pointnav_success") == ["delta", "beta", "alpha", "gamma"]
    page.click("th[data-key='name']")
    assert order(page) == sorted(ROWS)
    page.click("th[data-key='rank']")
    assert order(page) == by(board, SUITE.primary, descending=True)


def test_clicking_a_row_shows_its_provenance(page, board):
    assert page.evaluate("document.getElementById('provenance').innerText") == "(click a row)"
    row = board["rows"]["gamma"]
    page.click(f"tr[data-id='{row['id']}'] td:nth-child(4)")
    shown = page.evaluate("document.getElementById('provenance').innerText").splitlines()
    for key in ("id", "name", "sha256", "architecture", "input_size", "code_version", "profile", "suite_version",
                "created"):
        assert f"{key}: {row[key]}" in shown
    assert page.evaluate("Array.from(document.querySelectorAll('tr.selected'), tr => tr.dataset.id)") == [
        str(row["id"])]
    screenshot(page, "provenance")
