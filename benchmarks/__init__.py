"""Benchmarks: scripts, not timed tests (team rules). Run all with ``python -m benchmarks``.

Each ``benchmarks/bench_*.py`` module exposes ``main()`` and prints its figures as ratios against
a baseline measured in the same run; results are recorded in ``docs/benchmarks.md``.
"""
