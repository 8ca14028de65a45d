"""The tokenizer and vocabulary of InstructionNav's instructions.

Tokens are lower-case words, numbers and single punctuation marks (``"Leave the bedroom, turn
left."`` -> ``leave the bedroom , turn left .``). The vocabulary is every token of the train
episodes' instructions, sorted, after ``<pad>`` (id 0, what padding holds) and ``<unk>`` (id 1, a
token the train split never used). It is a committed file (``tasks/instructionnav/vocab.json``),
rewritten by ``crl-bench episodes --task instructionnav --split train``.
"""

from __future__ import annotations

import json
import re
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PAD, UNK = "<pad>", "<unk>"
"""The padding token (id 0) and the unknown token (id 1)."""
VOCAB_FORMAT_VERSION = 1
_TOKEN = re.compile(r"[a-z]+|[0-9]+|[^\sa-z0-9]")


def tokenize(text: str) -> list[str]:
    """Lower-case words, numbers and single punctuation marks of ``text``, in order."""
    return _TOKEN.findall(text.lower())


@dataclass(frozen=True)
class Vocabulary:
    """Token strings by id (``tokens[0] == PAD``, ``tokens[1] == UNK``) with counts from the split
    it was built from."""

    tokens: tuple[str, ...]
    counts: dict[str, int] = field(default_factory=dict, compare=False)

    def __post_init__(self):
        if self.tokens[:2] != (PAD, UNK) or len(set(self.tokens)) != len(self.tokens):
            raise ValueError(f"a vocabulary starts with {PAD!r}, {UNK!r} and has no repeated token")
        object.__setattr__(self, "_ids", {t: i for i, t in enumerate(self.tokens)})

    def __len__(self) -> int:
        return len(self.tokens)

    @classmethod
    def build(cls, texts: Iterable[str]) -> Vocabulary:
        """The vocabulary of every token in ``texts``."""
        counts = Counter(t for text in texts for t in tokenize(text))
        return cls((PAD, UNK, *sorted(counts)), dict(sorted(counts.items())))

    def ids(self, text: str) -> list[int]:
        """Token ids of ``text`` (unknown tokens: the id of ``UNK``)."""
        unk = self._ids[UNK]
        return [self._ids.get(t, unk) for t in tokenize(text)]

    def encode(self, text: str, max_length: int) -> tuple[np.ndarray, int]:
        """(ids (max_length,) int64 padded with 0, length): the first ``max_length`` token ids."""
        ids = self.ids(text)[:max_length]
        out = np.zeros(max_length, dtype=np.int64)
        out[: len(ids)] = ids
        return out, len(ids)

    def decode(self, ids) -> str:
        """The tokens of ``ids`` joined by spaces, padding dropped."""
        return " ".join(self.tokens[int(i)] for i in np.asarray(ids).reshape(-1) if int(i) != 0)

    def to_json(self, built_from: str) -> str:
        """The canonical text of the vocabulary file."""
        return json.dumps({"format_version": VOCAB_FORMAT_VERSION, "built_from": built_from,
                           "tokens": list(self.tokens), "counts": self.counts}, indent=0) + "\n"

    @classmethod
    def load(cls, path: Path) -> Vocabulary:
        """Read a vocabulary file; a named error if it is missing or malformed."""
        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"no vocabulary at {path}; build it with "
                                    "crl-bench episodes --task instructionnav --split train")
        data = json.loads(path.read_text())
        if data.get("format_version") != VOCAB_FORMAT_VERSION or not isinstance(data.get("tokens"), list):
            raise ValueError(f"{path}: not a vocabulary file of format {VOCAB_FORMAT_VERSION}; rebuild it with "
                             "crl-bench episodes --task instructionnav --split train")
        return cls(tuple(data["tokens"]), dict(data.get("counts", {})))
