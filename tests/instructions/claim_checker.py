"""An instruction claim checker, independent of the generator: it reads an instruction's text back
into claims and checks each against the house with geometry of its own.

What it shares with ``crl_bench.instructions.generate`` is only the language (the room and object
words, which clause says what); everything it checks is measured here, from the house's room boxes,
wall rectangles and furniture footprints and the episode's reference path:

- **orientation** ("turn around", "turn to your left", "walk forward"): the path's first direction
  (to its first point :data:`FIRST_LEG` m away) against the start heading, within
  :data:`ORIENT_TOLERANCE` of the sector the words name;
- **the start room** ("leave the bedroom"): the room box the start point is in;
- **rooms entered** ("go into the kitchen", "turn left into the hallway"): the next room box the
  path enters after the claims before it, of a type the word names; a turn said with it within
  :data:`DOOR_TURN_STEPS` points of that door;
- **turns** ("take a left"): the path's heading (each step's, averaged over two steps) changes by
  at least :data:`TURN_MIN` degrees to that side within :data:`TURN_SPAN` steps, after the claims
  before it and before the next door (:data:`TURN_BORDERLINE` to :data:`TURN_MIN`: borderline, neither
  true nor false); one turn of the path backs one claim only;
- **landmarks** ("walk past the sofa"): furniture of that category that the path comes within
  :data:`LANDMARK_DISTANCE` m of while in the furniture's room, after the claims before it, and that
  was in view on the way there: within :data:`VIEW_DISTANCE` m, inside the horizontal field of view
  (:data:`HFOV` plus :data:`VIEW_TOLERANCE`) of the direction of motion, with no wall rectangle
  crossing the sight line (an exact segment-rectangle test, not samples);
- **the stop** ("stop next to the fridge in the kitchen"): furniture of that category within
  :data:`LANDMARK_DISTANCE` m of the path's end, in a room of the type named.

Claims are checked in the order the text makes them, each no earlier along the path than the one
before it (a landmark told before the door into its room is false).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from crl_bench.instructions.generate import OBJECT_WORDS, ROOM_WORDS
from crl_bench.scenes.house import wall_rects

FIRST_LEG = 0.5
"""The path's first direction: to its first point at least this far (m) from the start."""
ORIENT_TOLERANCE = 15.0
"""Degrees of slack around each orientation's sector: around >= 135, left/right 45-135, forward <= 45."""
TURN_MIN = 45.0
"""Degrees of heading change that make a turn (the oracle's steps turn by 30 degrees)."""
TURN_BORDERLINE = 35.0
"""Degrees of heading change from which a turn claim is borderline rather than false: more than one
oracle turn (30 degrees, which the path also makes when it only jogs through a doorway)."""
TURN_SPAN = 6
"""Most steps (1.5 m) a turn takes: the heading changes by TURN_MIN within this many steps."""
DOOR_TURN_STEPS = 4
"""A turn said with a door ("turn left into the hallway") happens within this many points of it."""
LANDMARK_DISTANCE = 1.5
"""A landmark is passed (and the stop is next to its object) within this distance (m) of its footprint."""
VIEW_DISTANCE = 5.0
"""A landmark is in view from path points this close (m) to its footprint."""
HFOV = 79.0
"""The InstructionNav agent's horizontal field of view (degrees; habitat's ObjectNav camera)."""
VIEW_TOLERANCE = 5.0
"""Degrees added to each side of the field of view (the walk's headings are its steps', not the camera's)."""

_ROOMS = {w: t for t, words in ROOM_WORDS.items() for w in words}
_OBJECTS = {w: c for c, words in OBJECT_WORDS.items() for w in words}
_R = "|".join(sorted(map(re.escape, _ROOMS), key=len, reverse=True))
_O = "|".join(sorted(map(re.escape, _OBJECTS), key=len, reverse=True))
_D = "left|right"
_PATTERNS = [  # (kind, regex); groups: room / object / side
    ("orient", rf"^(?:turn (?:all the way )?(?P<around>around)|turn to your (?P<side>{_D})|walk forward"
               r"|go straight ahead)$"),
    ("orient_or_turn", rf"^turn (?P<side>{_D})$"),
    ("exit", rf"^(?:leave|exit|walk out of|go out of|head out of) the (?P<room>{_R})$"),
    ("turn_into", rf"^(?:turn (?P<side>{_D})|take a (?P<side2>{_D})|go (?P<side3>{_D})) into the (?P<room>{_R})$"),
    ("enter", rf"^(?:enter|go into|walk into|go through the door into|continue into|head into) the (?P<room>{_R})$"),
    ("turn", rf"^(?:turn|take a|make a|go|turn to the) (?P<side>{_D})$"),
    ("pass_turn", rf"^turn (?P<side>{_D}) (?:after|once you pass) the (?P<object>{_O})$"),
    ("pass", rf"^(?:walk past|go past|pass|walk by|continue past|after) the (?P<object>{_O})$"),
    ("stop", rf"^(?:stop next to|stop by|stop beside|wait next to|stop when you reach|wait by) the (?P<object>{_O})"
             rf"(?: in the (?P<room>{_R}))?$"),
    ("stop_room", rf"^in the (?P<room>{_R})$"),
]
_COMPILED = [(k, re.compile(p)) for k, p in _PATTERNS]


@dataclass
class Claim:
    """One thing an instruction says, and whether the house and path bear it out."""

    kind: str
    words: str
    true: bool = False
    borderline: bool = False
    """Neither true nor false: a turn of :data:`TURN_BORDERLINE` to :data:`TURN_MIN` degrees."""


@dataclass
class Report:
    """The claims of one instruction."""

    episode_id: str
    claims: list[Claim] = field(default_factory=list)

    @property
    def false(self) -> list[Claim]:
        return [c for c in self.claims if not c.true and not c.borderline]


def clauses(text: str) -> list[str]:
    """The instruction's clauses, lower case, connectors and sentence openers removed."""
    out = []
    for sentence in re.split(r"\.\s*", text.lower()):
        sentence = re.sub(r"^(?:then |next, |now )", "", sentence.strip())
        out += [c.strip() for c in re.split(r", and |, then |, | and ", sentence) if c.strip()]
    return out


def parse(text: str) -> list[tuple[str, dict]]:
    """``(kind, groups)`` of each clause; ValueError for a clause the checker does not read."""
    out = []
    for n, c in enumerate(clauses(text)):
        for kind, rx in _COMPILED:
            if kind.startswith("orient") and n > 0:
                continue  # the orientation is the first clause (a later "turn left" is a turn)
            m = rx.match(c)
            if m:
                g = {k: v for k, v in m.groupdict().items() if v}
                side = g.pop("side2", None) or g.pop("side3", None)
                if side:
                    g["side"] = side
                out.append((kind, g))
                break
        else:
            raise ValueError(f"a clause the checker does not read: {c!r} (in {text!r})")
    return out


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class PathGeometry:
    """The checker's own measures of a reference path in a house."""

    def __init__(self, house, path, start_heading: float):
        self.house, self.path, self.h0 = house, np.asarray(path, dtype=np.float64), float(start_heading)
        self.types = {r.id: r.type for r in house.rooms}
        self.walls = np.asarray(wall_rects(house.rooms, house.doors, house.config))
        self.point_rooms = [self.room_of(p) for p in self.path]
        self.entries = []  # (room id, index of its first point), a new entry each time the room box changes
        for k, r in enumerate(self.point_rooms):
            if r is not None and (not self.entries or self.entries[-1][0] != r):
                self.entries.append((r, k))
        self.headings = self._headings()

    def room_of(self, p) -> int | None:
        """The room whose box holds ``p`` strictly inside (None on a wall line or outside)."""
        inside = [r.id for r in self.house.rooms
                  if r.bounds[0] < p[0] < r.bounds[2] and r.bounds[1] < p[1] < r.bounds[3]]
        return inside[0] if len(inside) == 1 else None

    def _direction(self, a: int, b: int) -> float | None:
        v = self.path[b] - self.path[a]
        return math.atan2(v[1], v[0]) if np.hypot(*v) > 1e-6 else None

    def _headings(self) -> np.ndarray:
        """Unwrapped heading of each step (point k to k + 1; a zero-length step keeps the last one),
        averaged over two steps (the oracle's 30-degree zigzags cancel)."""
        h, last = [], self.h0
        for k in range(len(self.path) - 1):
            d = self._direction(k, k + 1)
            last = last if d is None else d
            h.append(last)
        h = np.unwrap(np.asarray(h if h else [self.h0]))
        return np.append((h[:-1] + h[1:]) / 2, h[-1:]) if len(h) > 1 else h

    def turn(self, side: int, lo: int, hi: int) -> tuple[int, int, float] | None:
        """The earliest turn to ``side`` (+1 left) between steps ``lo`` and ``hi``: ``(i, j, degrees)``
        with ``j - i <= TURN_SPAN`` and the heading changed by >= TURN_MIN from step i to j; else the
        largest change of >= TURN_BORDERLINE there (borderline); else None."""
        best = None
        for j in range(max(lo, 0) + 1, min(hi, len(self.headings) - 1) + 1):
            for i in range(max(lo, 0, j - TURN_SPAN), j):
                deg = math.degrees(side * (self.headings[j] - self.headings[i]))
                if deg >= TURN_MIN:
                    return i, j, deg
                if deg >= TURN_BORDERLINE and (best is None or deg > best[2]):
                    best = (i, j, deg)
        return best

    def initial_turn(self) -> float:
        """The path's first direction against the start heading (rad, + left)."""
        far = [k for k in range(1, len(self.path)) if np.hypot(*(self.path[k] - self.path[0])) >= FIRST_LEG]
        d = self._direction(0, far[0] if far else len(self.path) - 1)
        return 0.0 if d is None else _wrap(d - self.h0)

    def footprint_distance(self, obj, pts: np.ndarray) -> np.ndarray:
        (ox, oy), (ex, ey) = obj.position, obj.half_extent
        dx = np.maximum(np.abs(pts[:, 0] - ox) - ex, 0.0)
        dy = np.maximum(np.abs(pts[:, 1] - oy) - ey, 0.0)
        return np.hypot(dx, dy)

    def _nearest_on(self, obj, p) -> np.ndarray:
        (ox, oy), (ex, ey) = obj.position, obj.half_extent
        return np.array([min(max(p[0], ox - ex), ox + ex), min(max(p[1], oy - ey), oy + ey)])

    def wall_between(self, a, b) -> bool:
        """Whether the segment a-b crosses the inside of a wall rectangle (Liang-Barsky clipping)."""
        d = np.asarray(b, dtype=np.float64) - a
        for x0, y0, x1, y1 in self.walls:
            t0, t1, hit = 0.0, 1.0, True
            for p, q in ((-d[0], a[0] - x0), (d[0], x1 - a[0]), (-d[1], a[1] - y0), (d[1], y1 - a[1])):
                if abs(p) < 1e-12:
                    if q <= 0:
                        hit = False
                        break
                    continue
                t = q / p
                if p < 0:
                    t0 = max(t0, t)
                else:
                    t1 = min(t1, t)
                if t0 >= t1:
                    hit = False
                    break
            if hit:
                return True
        return False

    def seen_by(self, obj, upto: int) -> bool:
        """Whether ``obj`` was in view from some path point up to index ``upto``."""
        half = math.radians(HFOV / 2 + VIEW_TOLERANCE)
        for j in range(upto + 1):
            nxt = next((m for m in range(j + 1, len(self.path)) if np.hypot(*(self.path[m] - self.path[j])) > 1e-6),
                       None)
            heading = self._direction(j, nxt) if nxt is not None else self._direction(max(j - 1, 0), j)
            if heading is None:
                continue
            near = self._nearest_on(obj, self.path[j])
            if np.hypot(*(near - self.path[j])) > VIEW_DISTANCE:
                continue
            bearings = [math.atan2(t[1] - self.path[j][1], t[0] - self.path[j][0]) for t in (near, obj.position)]
            if min(abs(_wrap(b - heading)) for b in bearings) <= half and not self.wall_between(self.path[j], near):
                return True
        return False


def _sides(side: str) -> int:
    return 1 if side == "left" else -1


def check_instruction(house, episode) -> Report:
    """Check every claim of an InstructionNav episode's instruction against its house and reference path."""
    geo = PathGeometry(house, episode.reference_path, episode.start_heading)
    report = Report(episode.episode_id)
    cursor = 0

    turn_floor = 0  # a turn of the path backs one claim: the next starts after the last one's end

    def turn_at(claim: Claim, side: int, lo: int, hi: int) -> int | None:
        """Mark ``claim`` by the earliest turn to ``side`` in steps [lo, hi] (not before the last
        turn claimed): true, borderline or false; the turn's end step (None: no turn)."""
        nonlocal turn_floor
        found = geo.turn(side, max(lo, turn_floor), hi)
        claim.true = found is not None and found[2] >= TURN_MIN
        claim.borderline = found is not None and not claim.true
        if found is None:
            return None
        turn_floor = found[1]
        return found[1]

    def before_next_door() -> int:
        """The last step a turn said now can end at: the next door after the cursor (a turn after it
        would be told after that door)."""
        after = [k for _, k in geo.entries[1:] if k > cursor]
        return after[0] + DOOR_TURN_STEPS if after else len(geo.path)

    def next_entry(room_type: str) -> int | None:
        after = [(r, k) for r, k in geo.entries[1:] if k > cursor]
        return after[0][1] if after and geo.types[after[0][0]] == room_type else None

    def passed(category: str) -> int | None:
        best = None
        for obj in house.objects:
            if obj.category != category:
                continue
            dist = geo.footprint_distance(obj, geo.path)
            for i in range(cursor, len(geo.path) if best is None else best):
                if dist[i] <= LANDMARK_DISTANCE and geo.point_rooms[i] == obj.room_id and geo.seen_by(obj, i):
                    best = i
                    break
        return best

    for kind, g in parse(episode.goal["instruction"]):
        claim = Claim(kind, " ".join(f"{k}={v}" for k, v in g.items()))
        report.claims.append(claim)
        if kind in ("orient", "orient_or_turn"):
            a, tol = math.degrees(geo.initial_turn()), ORIENT_TOLERANCE
            if "around" in g:
                claim.true = abs(a) >= 135 - tol
            elif "side" in g:
                lo, hi = 45 - tol, 135 + tol
                claim.true = lo <= _sides(g["side"]) * a <= hi
                if not claim.true and kind == "orient_or_turn":  # or the first turn of the way
                    k = turn_at(claim, _sides(g["side"]), 0, before_next_door())
                    cursor = k if k is not None else cursor
            else:
                claim.true = abs(a) <= 45 + tol
        elif kind == "exit":
            start = next((r for r in geo.point_rooms if r is not None), None)
            claim.true = start is not None and geo.types[start] == _ROOMS[g["room"]]
        elif kind in ("enter", "turn_into"):
            k = next_entry(_ROOMS[g["room"]])
            claim.true = k is not None
            if claim.true and kind == "turn_into":
                turn_at(claim, _sides(g["side"]), k - DOOR_TURN_STEPS - TURN_SPAN // 2,
                        k + DOOR_TURN_STEPS + TURN_SPAN // 2)
            cursor = k if k is not None else cursor
        elif kind == "turn":
            k = turn_at(claim, _sides(g["side"]), cursor - TURN_SPAN // 2, before_next_door())
            cursor = k if k is not None else cursor
        elif kind in ("pass", "pass_turn"):
            k = passed(_OBJECTS[g["object"]])
            claim.true = k is not None
            cursor = k if k is not None else cursor
            if kind == "pass_turn":  # "turn left after the sofa": the pass, then a turn
                turn = Claim("turn", f"side={g['side']}")
                report.claims.append(turn)
                t = turn_at(turn, _sides(g["side"]), cursor - TURN_SPAN // 2, before_next_door())
                cursor = t if t is not None else cursor
        elif kind in ("stop", "stop_room"):
            if kind == "stop":
                end = geo.path[-1:]
                objs = [o for o in house.objects if o.category == _OBJECTS[g["object"]]
                        and geo.footprint_distance(o, end)[0] <= LANDMARK_DISTANCE]
                claim.true = bool(objs)
                if "room" in g:
                    room = Claim("stop_room", f"room={g['room']}")
                    report.claims.append(room)
                    room.true = any(geo.types[o.room_id] == _ROOMS[g["room"]] for o in objs)
            else:
                end_room = geo.room_of(geo.path[-1])
                claim.true = end_room is not None and geo.types[end_room] == _ROOMS[g["room"]]
    return report


def report_split(split: str) -> str:
    """Claims, false and borderline claims by kind over a committed InstructionNav split (Markdown)."""
    from collections import Counter

    from crl_bench.envs.episodes import load_episodes
    from crl_bench.scenes.house import generate_house

    house_split = "val" if split == "val_unseen" else "train"
    n, false, border, episodes, bad = Counter(), Counter(), Counter(), 0, 0
    for e in load_episodes("instructionnav", split):
        report = check_instruction(generate_house(house_split, e.house_index), e)
        episodes, bad = episodes + 1, bad + bool(report.false)
        for c in report.claims:
            n[c.kind] += 1
            false[c.kind] += not c.true and not c.borderline
            border[c.kind] += c.borderline
    lines = [f"{split}: {episodes} episodes, {sum(n.values())} claims, {sum(false.values())} false, "
             f"{sum(border.values())} borderline; {bad} episodes with a false claim", "",
             "| claim | claims | false | borderline |", "|---|---:|---:|---:|"]
    lines += [f"| {k} | {n[k]} | {false[k]} | {border[k]} |" for k in sorted(n)]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":  # python tests/instructions/claim_checker.py train val_seen val_unseen
    import sys

    for split in sys.argv[1:] or ("train", "val_seen", "val_unseen"):
        print(report_split(split))
