"""Every bad input of docs/bad_inputs.md gets an error naming the problem (no library traceback)."""

from __future__ import annotations

import pytest
from bad_input_cases import CASES, DOC, message_of


@pytest.mark.parametrize("name, make, fragment", CASES, ids=[c[0] for c in CASES])
def test_bad_input_is_named(name, make, fragment, tmp_path):
    msg = message_of(make, tmp_path)
    assert fragment in msg, msg
    assert "Traceback" not in msg


def test_the_table_lists_every_case():
    assert len(CASES) >= 25
    text = DOC.read_text()
    for name, _, _ in CASES:
        assert f"| {name} |" in text, f"docs/bad_inputs.md lacks {name!r}: run python tests/bad_input_cases.py"
