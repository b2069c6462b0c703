"""Robustness studies: many trials of one mission over a grid of link faults and mission
parameters, run by an engine (Ray), stored one row per trial, summarised with confidence
intervals (docs/studies.md).

``spec``: the study file and its grid; ``trial``: one trial, a pure function (CONTRIBUTING.md
rule 21); ``store``: the rows on disk (Parquet, resumable); ``stats`` and ``figures``: the
summary; ``engine``: the trials on Ray.
"""
