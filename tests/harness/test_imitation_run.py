"""`crl-bench run --learner bc` end to end at smoke scale through the CLI: the Table 2 layout with
val_seen/val_unseen columns and its controls, finished cells skipped, the task alias and the
named errors of tasks a learner cannot train."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from crl_bench.checkpoint import save_encoder
from crl_bench.cli import main
from crl_bench.harness.imitation import ShuffledInstructionAgent, ZeroEncoder, shuffled_donors
from crl_bench.harness.run import split_tasks
from crl_bench.models.encoders import make_encoder
from crl_bench.profiles import get_downstream_profile, get_il_profile


@pytest.fixture(scope="module")
def il_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("il")
    save_encoder(root / "enc", make_encoder("small_cnn", 64), {"method": "crl"})
    out = root / "run"
    argv = ["run", "--method", "crl", "blind", "random-agent", "--task", "instruction", "--learner", "bc",
            "--profile", "smoke", "--encoder", str(root / "enc"), "--out", str(out)]
    assert main(argv) == 0
    return out, argv


def test_cli_sweep_writes_table_2(il_sweep, capsys):
    out, _ = il_sweep
    table = (out / "il_results.md").read_text()
    header = next(line for line in table.splitlines() if line.startswith("| learner |"))
    for col in ("val_seen SPL", "val_seen Success", "val_seen nDTW", "val_seen DistanceToGoal", "val_unseen SPL",
                "val_unseen Success", "val_unseen nDTW", "val_unseen SDTW", "val_unseen OracleSuccess"):
        assert col in header
    rows = [line.split("|")[1:3] for line in table.splitlines() if line.startswith("| ") and "---" not in line]
    rows = [(a.strip(), b.strip()) for a, b in rows]
    assert {("bc", "crl"), ("bc", "crl (shuffled)"), ("bc", "blind"), ("-", "random-agent")} <= set(rows)
    assert ("bc", "blind (shuffled)") not in rows
    cell = out / "cells" / "crl" / "instructionnav-bc" / "seed0"
    for name in ("cell.json", "policy.safetensors", "metrics.csv", "checkpoint/state.safetensors",
                 "episodes_val_seen.jsonl", "episodes_val_unseen.jsonl", "episodes_val_unseen-shuffled.jsonl"):
        assert (cell / name).is_file(), name
    data = json.loads((cell / "cell.json").read_text())
    assert data["learner"] == "bc" and set(data["splits"]) == {"val_seen", "val_unseen"}
    assert data["splits"]["val_unseen"]["episodes"] == get_il_profile("smoke", "instructionnav").eval_episodes
    assert (out / "cells" / "random-agent" / "instructionnav" / "seed0" / "cell.json").is_file()
    assert list((out / "il_walks").glob("instructionnav-train-*/ep*.safetensors"))  # the sweep's walk cache
    csv_text = (out / "il_results.csv").read_text()
    assert csv_text.startswith("task,learner,method,split,n_seeds,spl_mean")
    assert "instructionnav/bc/crl (shuffled)/val_seen" in json.loads((out / "il_results.json").read_text())
    assert not (out / "results.md").exists()  # no RL cells were run


def test_second_invocation_skips_finished_cells(il_sweep, capsys):
    out, argv = il_sweep
    cells = sorted((out / "cells").rglob("cell.json"))
    stamps = [p.stat().st_mtime_ns for p in cells]
    assert main(argv) == 0
    assert [p.stat().st_mtime_ns for p in cells] == stamps
    assert "val_unseen SPL" in capsys.readouterr().out


def test_table_command_finds_il_cells(il_sweep, tmp_path, capsys):
    out, _ = il_sweep
    assert main(["table", "--runs", str(out), "--out", str(tmp_path)]) == 0
    assert "val_seen SPL" in capsys.readouterr().out
    assert (tmp_path / "il_results.md").is_file() and not (tmp_path / "results.md").exists()


def test_instructionnav_with_rl_is_a_named_error(tmp_path, capsys):
    assert main(["run", "--task", "instruction", "--profile", "smoke", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--learner bc" in err and "dagger" in err
    assert not (tmp_path / "cells").exists()


def test_task_alias_and_learner_tasks():
    assert split_tasks(["instruction"], ["bc"]) == ([], ["instructionnav"], False)
    assert split_tasks(["objectnav", "probe"], ["rl", "dagger"]) == (["objectnav"], ["objectnav"], True)
    rl, il, probing = split_tasks(["all"], ["rl"])
    assert "instructionnav" not in rl and not il and not probing  # --task all keeps today's RL tasks
    assert split_tasks(["all"], ["bc"])[1] == ["instructionnav", "instructionnav_v1", "objectnav", "imagenav"]
    with pytest.raises(ValueError, match="--learner rl"):
        split_tasks(["pointnav"], ["bc"])
    with pytest.raises(ValueError, match="unknown learner"):
        split_tasks(["objectnav"], ["ppo"])


def test_controls_need_an_imitation_learner(tmp_path, capsys):
    assert main(["run", "--method", "blind", "--task", "objectnav", "--profile", "smoke", "--out", str(tmp_path)]) == 2
    assert "imitation-learning control" in capsys.readouterr().err


def test_blind_encoder_and_shuffled_instructions():
    assert ZeroEncoder(7)(torch.ones(3, 3, 8, 8)).abs().sum() == 0
    donors = shuffled_donors("instructionnav", "val_unseen", [0, 1, 2, 3])
    own = shuffled_donors("instructionnav", "val_unseen", [0, 0])  # the donor of episode j is episode (j + n // 2) % n
    assert not np.array_equal(donors[0][0], own[0][0]) or donors[0][1] != own[0][1]

    class Echo:
        def reset(self):
            pass

        def act(self, observations):
            return int(observations["instruction_length"][0])

    agent = ShuffledInstructionAgent(Echo(), donors)
    lengths = []
    for _ in range(4):
        agent.reset()
        lengths.append(agent.act({"instruction": None, "instruction_length": None}))
    assert lengths == [d[1] for d in donors]
    with pytest.raises(ValueError, match="at least 2"):
        shuffled_donors("instructionnav", "val_seen", [0])


def test_dagger_on_objectnav_with_random_init(tmp_path):
    from crl_bench.harness.run import Grid, run

    table = run(Grid(["random-init"], ["objectnav"], profile="smoke", out=tmp_path, progress=False,
                     learners=("dagger",)))
    assert "test SPL" in table and "test SoftSPL" in table and "nDTW" not in table
    cell = tmp_path / "cells" / "random-init" / "objectnav-dagger" / "seed0"
    data = json.loads((cell / "cell.json").read_text())
    assert data["encoder"].startswith("small_cnn random init") and set(data["splits"]) == {"test"}
    assert "shuffled" not in data
    assert data["config"]["eval_max_distance"] == get_downstream_profile("smoke", "objectnav").eval_max_distance
    logs = (cell / "metrics.csv").read_text().splitlines()
    assert [line.split(",")[:4] for line in logs[1:]] == [["0", "0", "1.0", "2"], ["1", "0", "0.75", "4"]]


def test_scratch_trains_its_encoder_end_to_end(tmp_path):
    """scratch (the paper's "From Scratch" row): DAgger on ImageNav trains a fresh encoder inside the
    policy, through the cached walks (BC's iteration 0) and live collection, the goal image too."""
    from crl_bench.checkpoint import load_state
    from crl_bench.harness.run import Grid, run
    from crl_bench.probes.run import random_init_encoder

    table = run(Grid(["scratch"], ["imagenav"], profile="smoke", out=tmp_path, progress=False, learners=("dagger",)))
    assert "| dagger | scratch |" in table
    cell = tmp_path / "cells" / "scratch" / "imagenav-dagger" / "seed0"
    data = json.loads((cell / "cell.json").read_text())
    assert data["encoder"] == "small_cnn trained end to end from random init, seed 0"
    weights = load_state(cell / "policy.safetensors")[0]["policy"]
    trained = {k.removeprefix("pixel_encoder."): v for k, v in weights.items() if k.startswith("pixel_encoder.")}
    init = random_init_encoder("small_cnn", 64, 0).state_dict()
    assert set(trained) == set(init)
    assert any(not torch.equal(trained[k], init[k]) for k in init)  # the imitation loss moved it


def test_a_cell_another_process_holds_is_done_last(tmp_path, capsys):
    """Two `crl-bench run` processes sharing --out never train one cell at once: a held cell is
    left for the end (the others done first), then waited for, and finished once free."""
    import threading
    import time

    from crl_bench.files import exclusive
    from crl_bench.harness.imitation import cell_dir_of, run_il_cell
    from crl_bench.harness.run import Grid, run

    held, other = (cell_dir_of(tmp_path, "random-agent", "objectnav", "bc", s) for s in (0, 1))
    taken = threading.Event()

    def holder():  # the "other process": holds seed 0 until seed 1 is finished (or 60 s)
        with exclusive(held / ".lock", "a test"):
            taken.set()
            deadline = time.monotonic() + 60
            while not (other / "cell.json").exists() and time.monotonic() < deadline:
                time.sleep(0.05)

    thread = threading.Thread(target=holder)
    thread.start()
    assert taken.wait(10)
    cfg = get_il_profile("smoke", "objectnav", "bc")
    assert run_il_cell(cfg, "random-agent", None, held, "small_cnn", progress=False, wait=False) is None
    assert not (held / "cell.json").exists()
    run(Grid(["random-agent"], ["objectnav"], profile="smoke", seeds=2, out=tmp_path, progress=False, learners=("bc",)))
    thread.join()
    assert "being worked on by another process" in capsys.readouterr().out
    assert (other / "cell.json").stat().st_mtime_ns < (held / "cell.json").stat().st_mtime_ns


def test_the_room_oracle_control_stops_in_the_goal_room_and_only_on_instruction_tasks(tmp_path):
    """``room-oracle``: the oracle until it stands in the named object's room, then STOP; every
    episode ends in that room, and it is a named error on a task without an instruction."""
    from dataclasses import replace

    from crl_bench.envs.episodes import load_episodes
    from crl_bench.harness.imitation import ROOM_ORACLE, cell_dir_of, run_il_cell
    from crl_bench.scenes.house import generate_house

    cfg = replace(get_il_profile("smoke", "instructionnav_v1", "bc"), max_episode_steps=300)  # time to get there
    cell = run_il_cell(cfg, ROOM_ORACLE, None, cell_dir_of(tmp_path, ROOM_ORACLE, cfg.task, "bc", 0), "small_cnn",
                       progress=False)
    assert cell is not None
    path = cell_dir_of(tmp_path, ROOM_ORACLE, cfg.task, "bc", 0) / "episodes_val_unseen.jsonl"
    records = [json.loads(line) for line in path.read_text().splitlines()]
    episodes = load_episodes(cfg.task, "val_unseen")
    assert records
    for r in records:
        e = next(e for e in episodes if e.episode_id == r["episode_id"])
        house = generate_house("val", e.house_index)
        assert house.room_at(r["positions"][-1]) == house.objects[e.goal["object_id"]].room_id, r["episode_id"]
        assert r["distance_to_goal"] > 0.3, r  # it stopped inside the room, not at the object
    with pytest.raises(ValueError, match="room-oracle is a control of the instruction tasks"):
        run_il_cell(get_il_profile("smoke", "objectnav", "bc"), ROOM_ORACLE, None, tmp_path / "x", "small_cnn",
                    progress=False)


def test_one_split_without_the_shuffled_control(tmp_path):
    """``eval_split`` and ``shuffled_control=False`` (the leaderboard's ``small`` suite): the cell
    evaluates that split alone, every eligible episode when ``eval_episodes`` is None, and writes no
    control; a split the task does not evaluate on is refused by name."""
    from crl_bench.harness.imitation import cell_splits, eval_indices, run_il_cell
    from crl_bench.leaderboard.suite import get_suite

    cfg = get_il_profile("smoke", "instructionnav", eval_split="val_unseen", eval_episodes=3, shuffled_control=False)
    assert cell_splits(cfg) == ("val_unseen",)
    assert cell_splits(cfg.replace(eval_split=None)) == ("val_seen", "val_unseen")
    with pytest.raises(ValueError, match="valid: val_seen, val_unseen"):
        cell_splits(cfg.replace(eval_split="test"))
    cell = run_il_cell(cfg, "random-init", None, tmp_path / "cell", "small_cnn", progress=False,
                       walks_dir=tmp_path / "walks")
    assert set(cell["splits"]) == {"val_unseen"} and "shuffled" not in cell
    assert cell["splits"]["val_unseen"]["episodes"] == 3
    assert sorted(p.name for p in (tmp_path / "cell").glob("episodes_*")) == ["episodes_val_unseen.jsonl"]
    small = get_il_profile("small", "instructionnav", **dict(get_suite("small").il_overrides))
    assert len(eval_indices(small, "val_unseen")) == 100  # every val_unseen episode, not the profile's first 25
