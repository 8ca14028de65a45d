"""The grid of ``crl-bench run``: one Grid object, three kinds of cells behind one interface."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from crl_bench.harness.grid import Cell, CellKind, Grid
from crl_bench.harness.run import plan


def test_a_grid_plans_its_kinds_of_cells_in_order_behind_one_interface(tmp_path):
    grid = Grid(["crl"], ["objectnav", "probe"], profile="smoke", seeds=2, encoder=tmp_path / "enc",
                out=tmp_path / "out", learners=("rl", "bc"))
    kinds = plan(grid)
    assert [k.name for k in kinds] == ["rl", "imitation", "probe"]
    assert all(isinstance(k, CellKind) for k in kinds)
    rl, il, probe = (list(itertools.islice(k.cells(grid), n)) for k, n in zip(kinds, (3, 3, 1)))
    assert all(isinstance(c, Cell) for c in rl + il + probe)
    cells = grid.out / "cells"
    assert [c.dir for c in rl] == [cells / "crl" / "objectnav" / f"seed{s}" for s in (0, 1)]
    assert [c.dir for c in il] == [cells / "crl" / "objectnav-bc" / f"seed{s}" for s in (0, 1)]
    assert [c.dir for c in probe] == [cells / "crl" / "probe" / "seed0"]  # the floor's come after it ran
    assert not (grid.out / "pretrain").exists()  # listing cells runs nothing (the encoder was given)


def test_a_grid_takes_the_clis_lists_and_paths():
    grid = Grid(["crl", "rnd"], "all", out="runs/x", pretrain_overrides=None)
    assert grid.methods == ("crl", "rnd") and grid.tasks == ("all",) and grid.out == Path("runs/x")
    assert grid.pretrain_overrides == {}
    with pytest.raises(ValueError, match="single --method"):
        plan(Grid(["crl", "rnd"], ["objectnav"], encoder=Path("enc")))
