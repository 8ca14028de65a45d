"""The instruction claim checker (``claim_checker.py``, geometry of its own, not the generator's):
it reads every committed instruction, agrees with the houses where the generator is known to be
right, and catches instructions broken on purpose."""

from __future__ import annotations

import re

import pytest
from claim_checker import check_instruction, parse

from crl_bench.envs.episodes import load_episodes
from crl_bench.instructions.generate import OBJECT_WORDS, ROOM_WORDS
from crl_bench.scenes.house import generate_house

SPLITS = {"train": "train", "val_seen": "train", "val_unseen": "val"}
"""InstructionNav's episode sets and the house split of each."""


def checked(split: str, episode, text: str | None = None):
    from dataclasses import replace

    if text is not None:
        episode = replace(episode, goal={**episode.goal, "instruction": text})
    return check_instruction(generate_house(SPLITS[split], episode.house_index), episode)


@pytest.mark.parametrize("split", SPLITS)
def test_the_checker_reads_every_clause_of_every_committed_instruction(split):
    for e in load_episodes("instructionnav", split):
        kinds = [k for k, _ in parse(e.goal["instruction"])]
        assert kinds.count("exit") <= 1 and kinds[-1] in ("stop", "stop_room"), e.episode_id


def test_the_start_room_and_the_stop_object_are_always_right():
    """What the generator is known to get right (the start room, the goal object and its room), the
    checker finds true in every val_unseen episode."""
    for e in load_episodes("instructionnav", "val_unseen"):
        report = checked("val_unseen", e)
        assert all(c.true for c in report.claims if c.kind in ("exit", "stop", "stop_room")), e.episode_id


def _last(text: str, words) -> re.Match | None:
    """The last of ``words`` in ``text`` (whole words; longer names first)."""
    names = sorted(words, key=len, reverse=True)
    hits = list(re.finditer(r"\b(" + "|".join(map(re.escape, names)) + r")\b", text))
    return hits[-1] if hits else None


def broken(text: str, house) -> dict[str, str | None]:
    """The instruction with one edit each: its last object word -> a category the house lacks; its
    last room word -> another room type; its last left/right -> the other side (None: no such word)."""
    def swap(m, new):
        return None if m is None or new is None else text[:m.start()] + new + text[m.end():]

    kind_of = {w: k for k, ws in {**OBJECT_WORDS, **ROOM_WORDS}.items() for w in ws}
    absent = [c for c in OBJECT_WORDS if c not in house.categories()]
    room = _last(text, kind_of.keys() - {w for ws in OBJECT_WORDS.values() for w in ws})
    other_room = None if room is None else next(t for t in ROOM_WORDS if t not in (kind_of[room.group(1)], "hallway"))
    side = _last(text, ("left", "right"))
    return {"object": swap(_last(text, [w for ws in OBJECT_WORDS.values() for w in ws]),
                           OBJECT_WORDS[absent[0]][0] if absent else None),
            "room": swap(room, None if other_room is None else ROOM_WORDS[other_room][0]),
            "side": swap(side, None if side is None else {"left": "right", "right": "left"}[side.group(1)])}


def test_instructions_broken_on_purpose_are_caught():
    """Each edit makes a claim false: the goal object's category, a room's type, a turn's side."""
    episodes = [e for e in load_episodes("instructionnav", "val_unseen") if not checked("val_unseen", e).false]
    assert len(episodes) >= 50
    tried, caught = dict.fromkeys(("object", "room", "side"), 0), dict.fromkeys(("object", "room", "side"), 0)
    for e in episodes[:40]:
        for what, text in broken(e.goal["instruction"], generate_house("val", e.house_index)).items():
            if text is not None:
                tried[what] += 1
                caught[what] += bool(checked("val_unseen", e, text).false)
    assert min(tried.values()) >= 10, tried
    assert caught["object"] == tried["object"] and caught["room"] == tried["room"], (caught, tried)
    assert caught["side"] >= 0.9 * tried["side"], (caught, tried)  # a claimed side may also fit a later turn
