"""The leaderboard script: ``python leaderboard/submit.py submit DIR --name NAME`` is
``crl-bench leaderboard submit DIR --name NAME`` (also check, show, remove, page)."""

import sys

from crl_bench.cli import main

if __name__ == "__main__":
    sys.exit(main(["leaderboard", *sys.argv[1:]]))
