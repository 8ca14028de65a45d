"""The leaderboard: submitted encoders validated (no submitted code ever runs), evaluated by a fixed
versioned suite, stored in an embedded SQLite database, ranked on a static page.

- :mod:`~crl_bench.leaderboard.validate`: a submission's checks, each failure a named error;
- :mod:`~crl_bench.leaderboard.store`: the database (WAL mode, one row per submission, atomic);
- :mod:`~crl_bench.leaderboard.suite`: the evaluation suites (probes and frozen-encoder cells);
- :mod:`~crl_bench.leaderboard.page`: the HTML page and the Markdown table.

Validation and the store import neither ManiSkill nor SAPIEN.
"""
