"""Whether two oracle-walk caches (:mod:`crl_bench.il.walks`) hold the same walks: per episode file,
the sha256 of its tensors (frames, labels, previous actions, goal) that each file's metadata records.
Used to show that InstructionNav's walks are the same with and without sliding (the oracle never
collides), so BC policies trained on either are the same.

Usage: python baselines/instruction_small/compare_walks.py CACHE_DIR_A CACHE_DIR_B
"""

from __future__ import annotations

import sys
from pathlib import Path

from safetensors import safe_open


def main() -> None:
    a_dir, b_dir = (Path(p) for p in sys.argv[1:3])
    same = different = missing = 0
    for fa in sorted(a_dir.glob("ep*.safetensors")):
        fb = b_dir / fa.name
        if not fb.is_file():
            missing += 1
            continue
        sha = [safe_open(str(f), framework="numpy").metadata()["sha256"] for f in (fa, fb)]
        same, different = (same + 1, different) if sha[0] == sha[1] else (same, different + 1)
    print(f"{same} walks the same, {different} different, {missing} missing in {b_dir}")


if __name__ == "__main__":
    main()
