"""The leaderboard: bad submissions refused with named errors and the store unchanged; concurrent
writers; a real smoke-suite submission from check to a ranked row on the page, reproduced."""

from __future__ import annotations

import json
import multiprocessing as mp
import sqlite3
import threading
from html.parser import HTMLParser

import pytest
import torch
from safetensors.torch import load_file, save_file

from crl_bench.checkpoint import save_encoder
from crl_bench.cli import main
from crl_bench.leaderboard import store
from crl_bench.leaderboard import validate as V
from crl_bench.leaderboard.page import markdown, write_page
from crl_bench.leaderboard.suite import get_suite
from crl_bench.models.encoders import make_encoder


def encoder_dir(path, size=64, seed=0):
    torch.manual_seed(seed)
    save_encoder(path, make_encoder("small_cnn", size), {"method": "test"})
    return path


def _edit_manifest(d, **changes):
    m = json.loads((d / "manifest.json").read_text())
    m.update(changes)
    (d / "manifest.json").write_text(json.dumps(m))


def _edit_tensors(d, fn):
    t = load_file(d / "encoder.safetensors")
    fn(t)
    save_file(t, d / "encoder.safetensors")
    _edit_manifest(d, encoder_sha256=None)


def _first_float(t):
    return next(k for k, v in t.items() if v.is_floating_point() and v.ndim > 1)


BAD = {
    "not a directory": (lambda d: (d / "x").write_text("x") and d / "x", "not a directory"),
    "no manifest": (lambda d: (encoder_dir(d) / "manifest.json").unlink() or d, "no manifest.json"),
    "pickle renamed": (lambda d: torch.save({"w": torch.ones(2)}, encoder_dir(d) / "encoder.safetensors") or d,
                       "pickle or torch zip"),
    "truncated": (lambda d: (encoder_dir(d) / "encoder.safetensors").write_bytes(
        (d / "encoder.safetensors").read_bytes()[:300]) and d, "corrupt"),
    "unknown architecture": (lambda d: _edit_manifest(encoder_dir(d), architecture="vit_h") or d, "vit_h"),
    "bad schema": (lambda d: _edit_manifest(encoder_dir(d), input_size="big") or d, "input_size"),
    "wrong shape": (lambda d: _edit_tensors(encoder_dir(d), lambda t: t.update(
        {_first_float(t): torch.zeros(3, 3)})) or d, "shape"),
    "non-finite": (lambda d: _edit_tensors(encoder_dir(d), lambda t: t[_first_float(t)].fill_(float("nan"))) or d,
                   "non-finite"),
    "unsupported size": (lambda d: encoder_dir(d, size=48), "input_size 48"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_submissions_are_refused_by_name_and_store_nothing(case, tmp_path, capsys):
    make, message = BAD[case]
    (tmp_path / "sub").mkdir()
    target = make(tmp_path / "sub")
    db = tmp_path / "lb.sqlite"
    assert main(["leaderboard", "submit", str(target), "--name", "x", "--suite", "smoke", "--db", str(db),
                 "--work", str(tmp_path / "work")]) == 2
    assert message in capsys.readouterr().err
    assert store.rows(db) == [] and not (tmp_path / "work").exists()


def test_size_limit(tmp_path, monkeypatch):
    monkeypatch.setattr(V, "MAX_BYTES", 1000)
    with pytest.raises(V.SubmissionError, match="limit"):
        V.check(encoder_dir(tmp_path / "sub"))


def _row(name, metrics):
    return {"name": name, "sha256": "s", "architecture": "a", "input_size": 64, "code_version": "c", "profile": "p",
            "suite_version": "v", "metrics": metrics}


def test_the_committed_text_mirror_rebuilds_the_database(tmp_path):
    """Every write rewrites <db>.jsonl (one row per line, a readable diff); a clone without the
    .sqlite file gets the same rows back from it, ids and dates kept; a damaged line is named."""
    db = tmp_path / "lb.sqlite"
    store.add(db, _row("a", {"m": 0.5, "_se": {"m": 0.01}}))
    store.add(db, _row("b", {"m": 0.25}))
    store.remove(db, 1)
    store.add(db, _row("c", {"m": 0.75}))
    text = store.text_path(db).read_text().splitlines()
    before = store.rows(db)
    assert [json.loads(line)["name"] for line in text] == ["b", "c"] == [r["name"] for r in before]
    for f in tmp_path.glob("lb.sqlite*"):
        f.unlink()
    assert store.rows(db) == before  # rebuilt from the text: ids 2 and 3, their dates
    assert store.add(db, _row("d", {})) == 4
    store.text_path(db).write_text("{not json\n")
    for f in tmp_path.glob("lb.sqlite*"):
        f.unlink()
    with pytest.raises(store.StoreError, match="line 1: not a leaderboard row"):
        store.rows(db)
    assert not db.exists()  # no empty board left behind


def _writer(db, k):
    for i in range(10):
        store.add(db, _row(f"w{k}-{i}", {"m": float(i)}))


def test_concurrent_writers_both_land(tmp_path):
    db = tmp_path / "lb.sqlite"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(db, k)) for k in range(2)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(120)
    assert [p.exitcode for p in procs] == [0, 0]
    assert len(store.rows(db, "v")) == 20
    with pytest.raises(store.StoreError, match="no submission with id 999"):
        store.remove(db, 999)


def _held(db, seconds):
    """Another writer holding a write lock on a new rollback-journal file for ``seconds``: SQLite
    answers a switch to WAL meanwhile with "locked" at once, without waiting (its deadlock rule)."""
    holder = sqlite3.connect(db, isolation_level=None, check_same_thread=False)
    holder.execute("CREATE TABLE other (x)")
    holder.execute("BEGIN IMMEDIATE")
    timer = threading.Timer(seconds, lambda: (holder.execute("COMMIT"), holder.close()))
    timer.start()
    return timer


def test_connect_waits_for_a_writer_while_it_switches_a_new_file_to_wal(tmp_path):
    db = tmp_path / "lb.sqlite"
    timer = _held(db, 0.3)
    con = store.connect(db)
    timer.join()
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()
    assert store.add(db, _row("a", {})) == 1


def test_connect_names_a_lock_that_outlasts_the_wait(tmp_path, monkeypatch):
    monkeypatch.setattr(store, "BUSY_SECONDS", 0.2)
    db = tmp_path / "lb.sqlite"
    timer = _held(db, 1.5)
    with pytest.raises(store.StoreError, match="stayed locked by another writer"):
        store.connect(db)
    timer.join()


class _Cells(HTMLParser):
    def __init__(self):
        super().__init__()
        self.rows, self.headers = [], []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "tr" and "data-id" in attrs:
            self.rows.append(attrs["data-id"])
        if tag == "th":
            self.headers.append(attrs.get("data-key"))


def test_smoke_submission_from_check_to_a_ranked_row_reproduced(tmp_path, capsys):
    sub, db, work = encoder_dir(tmp_path / "sub"), tmp_path / "lb.sqlite", tmp_path / "work"
    args = ["--suite", "smoke", "--db", str(db), "--work", str(work)]
    assert main(["leaderboard", "check", str(sub), *args]) == 0
    assert main(["leaderboard", "submit", str(sub), "--name", "random-init", *args]) == 0
    assert main(["leaderboard", "submit", str(encoder_dir(tmp_path / "other", seed=1)), "--name", "other",
                 *args]) == 0
    rows = store.rows(db)
    assert [r["name"] for r in rows] == ["random-init", "other"] and "pointnav_softspl" in rows[0]["metrics"]
    again = tmp_path / "again.sqlite"  # the same weights evaluated afresh give the same numbers
    assert main(["leaderboard", "submit", str(sub), "--name", "random-init", "--suite", "smoke", "--db", str(again),
                 "--work", str(tmp_path / "work2")]) == 0
    assert store.rows(again)[0]["metrics"] == rows[0]["metrics"]
    assert main(["leaderboard", "page", *args, "--out", str(tmp_path / "page")]) == 0
    parser = _Cells()
    parser.feed((tmp_path / "page" / "index.html").read_text())
    assert sorted(parser.rows) == sorted(str(r["id"]) for r in rows) and "pointnav_softspl" in parser.headers
    md = (tmp_path / "page" / "leaderboard.md").read_text()
    assert get_suite("smoke").version in md
    se = rows[0]["metrics"]["_se"]["pointnav_softspl"]  # two seeds: their standard error, shown beside the mean
    assert f"{rows[0]['metrics']['pointnav_softspl']:.3f} ± {se:.3f}" in md and "_se" not in parser.headers
    assert main(["leaderboard", "remove", str(rows[1]["id"]), *args]) == 0
    assert [r["name"] for r in store.rows(db)] == ["random-init"]
    capsys.readouterr()


def test_cells_show_their_uncertainty():
    from crl_bench.leaderboard.page import cell_text

    m = {"a": 0.25, "b": 0.5, "c": 0.125, "_se": {"b": 0.0625}, "_interval95": {"c": [0.0625, 0.25]}}
    assert [cell_text(m, k) for k in ("a", "b", "c", "d")] == ["0.250", "0.500 ± 0.062", "0.125 [0.062, 0.250]", "-"]


def _il_cells(root, per_seed: list[dict[str, list[float]]]) -> list:
    """Imitation cell directories of one metric, ``spl``: per seed, ``{house: [episode values]}``."""
    import json

    dirs = []
    for k, houses in enumerate(per_seed):
        d = root / f"seed{k}"
        d.mkdir(parents=True)
        eps = [{"episode_id": f"instructionnav-val_unseen-{h}-{i:02d}", "spl": v, "steps": 3}
               for h, vs in houses.items() for i, v in enumerate(vs)]
        (d / "episodes_val_unseen.jsonl").write_text("".join(json.dumps(e) + "\n" for e in eps))
        mean = sum(e["spl"] for e in eps) / len(eps)
        (d / "cell.json").write_text(json.dumps({"splits": {"val_unseen": {"episodes": len(eps), "spl": mean}}}))
        dirs.append(d)
    return dirs


def test_imitation_intervals_resample_houses_and_seeds(tmp_path):
    from crl_bench.leaderboard.suite import il_intervals

    key = "instructionnav_bc_val_unseen_spl"
    same = _il_cells(tmp_path / "same", [{"0000": [0.5, 0.5], "0001": [0.5]}] * 3)
    assert il_intervals("instructionnav", same) == {key: [0.5, 0.5]}  # nothing varies: no width
    seeds = _il_cells(tmp_path / "seeds", [{"0000": [0.0], "0001": [0.0]}, {"0000": [1.0], "0001": [1.0]}])
    assert il_intervals("instructionnav", seeds)[key] == [0.0, 1.0]  # only the seeds differ: either seed alone
    houses = _il_cells(tmp_path / "houses", [{"0000": [0.0, 0.0], "0001": [1.0, 1.0]}] * 2)
    assert il_intervals("instructionnav", houses)[key] == [0.0, 1.0]  # only the houses differ: either house alone
    many = _il_cells(tmp_path / "many", [{f"{h:04d}": [float(h % 2)] * 4 for h in range(40)}] * 3)
    lo, hi = il_intervals("instructionnav", many)[key]
    assert 0.3 < lo < 0.5 < hi < 0.7  # 40 houses, half of them 1: the mean 0.5, SE ~0.08
    (tmp_path / "many" / "seed1" / "episodes_val_unseen.jsonl").unlink()
    assert il_intervals("instructionnav", many) == {}  # a cell without its episodes: no interval (± SE shown)


def test_uncertainty_is_added_to_a_row_but_its_numbers_never_change(tmp_path):
    db = tmp_path / "lb.sqlite"
    row_id = store.add(db, _row("a", {"m": 0.5, "n": 0.25, "_se": {"m": 0.01}}))
    store.add_uncertainty(db, row_id, "_interval95", {"m": [0.4, 0.6]})
    store.add_uncertainty(db, row_id, "_interval95", {"m": [0.4, 0.6], "n": [0.2, 0.3]})  # the same again: fine
    (row,) = store.rows(db)
    assert row["metrics"] == {"m": 0.5, "n": 0.25, "_se": {"m": 0.01},
                              "_interval95": {"m": [0.4, 0.6], "n": [0.2, 0.3]}}
    assert row["id"] == row_id and store.text_path(db).read_text().count("_interval95") == 1  # the mirror follows
    for key, entries, match in [("m", {"m": 1.0}, "is a metric"), ("_interval95", {"x": [0, 1]}, "no metric 'x'"),
                                ("_interval95", {"m": [0.0, 1.0]}, "already holds"),
                                ("_se", {"m": 0.5}, "already holds")]:
        with pytest.raises(store.StoreError, match=match):
            store.add_uncertainty(db, row_id, key, entries)
    with pytest.raises(store.StoreError, match="no submission with id 99"):
        store.add_uncertainty(db, 99, "_se", {"m": 0.01})
    assert store.rows(db) == [row]  # nothing refused was written


def test_markdown_ranks_best_first(tmp_path):
    rows = [{"id": 1, "name": "a", "baseline": 0, "metrics": {"m": 0.1}},
            {"id": 2, "name": "b", "baseline": 1, "metrics": {"m": 0.5}}]
    text = markdown(rows, "m", "v1")
    assert text.index("| 1 | 2 | b (baseline)") < text.index("| 2 | 1 | a")
    page = write_page(rows, "m", "v1", tmp_path / "p.html").read_text()
    assert page.index('data-id="2"') < page.index('data-id="1"') and "title=" in page


def test_ranks_tie_where_the_95_intervals_overlap():
    """Chatbot Arena's rule: 1 + the rows whose interval lies wholly above this row's."""
    from crl_bench.leaderboard.page import tied_ranks

    rows = [{"metrics": {"m": 0.50, "_interval95": {"m": [0.45, 0.55]}}},
            {"metrics": {"m": 0.48, "_se": {"m": 0.01}}},          # [0.460, 0.500]: overlaps the first
            {"metrics": {"m": 0.40, "_interval95": {"m": [0.38, 0.44]}}},  # below both: rank 3
            {"metrics": {"m": 0.40}},                              # a point inside the third's interval
            {"metrics": {}}]                                       # no ranked metric: no rank
    assert tied_ranks(rows, "m") == [1, 1, 3, 3, None]
    assert tied_ranks([{"metrics": {"m": 0.5}}, {"metrics": {"m": 0.4}}], "m") == [1, 2]  # points: no ties


def test_an_onnx_encoder_of_any_architecture_lands_a_row(tmp_path, capsys):
    from crl_bench.models.onnx_encoder import export_onnx

    torch.manual_seed(0)
    onnx_file = export_onnx(make_encoder("small_cnn", 64), tmp_path / "mine.onnx", 64)
    db, work = tmp_path / "lb.sqlite", tmp_path / "work"
    args = ["--suite", "smoke", "--db", str(db), "--work", str(work)]
    assert main(["leaderboard", "check", str(onnx_file), *args]) == 0
    assert main(["leaderboard", "submit", str(onnx_file), "--name", "mine", *args]) == 0
    (row,) = store.rows(db)
    assert row["architecture"] == "onnx" and 0.0 <= row["metrics"]["pointnav_softspl"] <= 1.0
    capsys.readouterr()


def test_an_imitation_suite_ranks_by_its_cells_and_older_versions_keep_their_page(tmp_path, capsys):
    sub, db, work = encoder_dir(tmp_path / "sub"), tmp_path / "lb.sqlite", tmp_path / "work"
    assert main(["leaderboard", "submit", str(sub), "--name", "old", "--suite", "smoke", "--db", str(db),
                 "--work", str(work)]) == 0
    args = ["--suite", "smoke-il", "--db", str(db), "--work", str(work)]
    assert main(["leaderboard", "submit", str(sub), "--name", "il", *args]) == 0
    (row,) = store.rows(db, get_suite("smoke-il").version)
    spl = row["metrics"]["instructionnav_bc_val_unseen_spl"]
    assert 0.0 <= spl <= 1.0 and "instructionnav_bc_val_unseen_spl" in row["metrics"]["_se"]  # two seeds
    lo, hi = row["metrics"]["_interval95"]["instructionnav_bc_val_unseen_spl"]  # houses and seeds resampled
    assert 0.0 <= lo <= spl <= hi <= 1.0
    assert (work / "il_walks").is_dir()  # the oracle's walks, rendered once for every submission
    assert main(["leaderboard", "page", *args, "--out", str(tmp_path / "page")]) == 0
    index = (tmp_path / "page" / "index.html").read_text()
    old = get_suite("smoke").version
    assert f"href='{old}.html'" in index and "il" in index
    assert "old" in (tmp_path / "page" / f"{old}.md").read_text()  # the older version's rows, under it
    capsys.readouterr()


def test_imitation_cells_side_by_side_give_the_numbers_of_one_by_one(tmp_path, capsys):
    import shutil

    sub = encoder_dir(tmp_path / "sub")
    rows = {}
    for jobs in (2, 1):  # the walks rendered by the first run, shared with the second (as on the board)
        db, work = tmp_path / f"lb{jobs}.sqlite", tmp_path / f"work{jobs}"
        if jobs == 1:
            shutil.copytree(tmp_path / "work2" / "il_walks", work / "il_walks")
        assert main(["leaderboard", "submit", str(sub), "--name", f"jobs{jobs}", "--suite", "smoke-il",
                     "--db", str(db), "--work", str(work), "--jobs", str(jobs)]) == 0
        (rows[jobs],) = store.rows(db, get_suite("smoke-il").version)
    assert rows[2]["metrics"] == rows[1]["metrics"]
    assert len(rows[1]["metrics"]["_se"]) > 0  # several seeds' cells were there to compare
    capsys.readouterr()
    assert main(["leaderboard", "submit", str(sub), "--name", "x", "--suite", "smoke-il", "--jobs", "-1",
                 "--db", str(tmp_path / "x.sqlite"), "--work", str(tmp_path / "x")]) != 0
    assert "--jobs must be >= 0" in capsys.readouterr().err


def test_baselines_at_several_pretraining_seeds_get_one_row_of_their_mean_and_interval(tmp_path):
    from crl_bench.leaderboard.page import html_page, over_seeds

    rows = [dict(_row(f"crl (small, seed {k})", {"m": v, "n": 1.0, "_interval95": {"m": [v - 0.1, v + 0.1]}}),
                 id=k + 1, baseline=True) for k, v in enumerate((0.2, 0.4, 0.3))]
    rows += [dict(_row("random (small, seed 0)", {"m": 0.9}), id=9, baseline=True),  # one seed: no such row
             dict(_row("crl (small, seed 3)", {"m": 5.0}), id=10, baseline=False),  # not a baseline
             dict(_row("crl (small, seed 0, ONNX)", {"m": 5.0}), id=11, baseline=True)]  # another name
    (agg,) = over_seeds(rows)
    assert agg["name"] == "crl (small, seeds 0,1,2)" and agg["metrics"]["m"] == pytest.approx(0.3)
    se = 0.1 / 3 ** 0.5  # std 0.1 over 3 encoders
    assert agg["metrics"]["_se"]["m"] == pytest.approx(se)
    # the t interval of 3 values (t(0.975, 2) = 4.3027, a table value), not the encoders' own intervals
    assert agg["metrics"]["_interval95"]["m"] == pytest.approx([0.3 - 4.3027 * se, 0.3 + 4.3027 * se], abs=1e-4)
    md = markdown(rows, "m", "v", columns=("m",))
    first, rest = md.split("Baselines over pretraining seeds", 1)
    assert "| n |" not in md and "| m |" in first  # only the suite's shown columns
    assert "crl (small, seeds 0,1,2)" in rest and "0.300 [0.052, 0.548]" in rest
    assert "seeds" not in first.split("\n", 1)[1]
    assert "<table id='seeds'>" in html_page(rows, "m", "v", columns=("m",))
    assert "<table id='seeds'>" not in html_page(rows[3:], "m", "v")  # no method at two seeds: no second table
