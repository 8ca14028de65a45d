"""The reference rows printed beside a user's small downstream table (``crl-bench run``)."""

from __future__ import annotations

from crl_bench.harness.references import reference_table
from crl_bench.profiles import get_downstream_profile


def test_reference_rows_say_what_they_are_and_whether_their_settings_match(tmp_path):
    small = {"objectnav": get_downstream_profile("small", "objectnav")}
    text = reference_table(["objectnav"], small)
    rows = {line.split(" | ")[0].strip("| "): line for line in text.splitlines() if "(reference)" in line}
    assert set(rows) == {"random (reference)", "scratch (reference)", "random agent (reference)"}
    assert "| this run's |" in rows["scratch (reference)"] and "| no policy |" in rows["random agent (reference)"]
    assert "code c3d1539" in text
    other = reference_table(["objectnav"], {"objectnav": small["objectnav"].replace(lr=1e-3, max_episode_steps=99)})
    assert "differ: lr, max_episode_steps" in other
    assert reference_table(["objectnav"], small, root=tmp_path) is None  # not a clone: no references


def test_the_users_rows_head_the_reference_table():
    small = {"objectnav": get_downstream_profile("small", "objectnav")}
    mine = [{"method": "crl", "task": "objectnav", "seed": s, "success": v, "spl": v, "softspl": 2 * v,
             "distance_to_goal": 2.0, "_dir": "x"} for s, v in enumerate((0.0, 0.25))]
    mine.append({"method": "crl", "task": "pointnav", "seed": 0, "success": 1.0, "spl": 1.0, "softspl": 1.0,
                 "distance_to_goal": 0.0, "_dir": "y"})  # a task the references do not have: not shown
    lines = [x for x in reference_table(["objectnav"], small, mine=mine).splitlines() if x.startswith("| ")]
    assert lines[1].startswith("| crl (this run) | this run's | 0.125 (0.125) | 0.125 (0.125) | 0.250 (0.250) |")
    assert all("(reference)" in x for x in lines[2:]) and len(lines) == 5  # header, mine, three references
    assert "pointnav" not in lines[0]
