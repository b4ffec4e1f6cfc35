"""``eis bench``: whole missions on generated rooms, scored against the scenario's truth.

- :mod:`services.bench.main`: the CLI (``eis bench rooms``).
- :mod:`services.bench.rooms`: the sweep (seeds, room files, jobs, local pool or Ray).
- :mod:`services.bench.run`: one mission as an ``eis up`` subprocess -> one CSV row.
- :mod:`services.bench.metrics`: pure scoring of a summary.json against the truth.
- :mod:`services.bench.report`: results.csv, the final table, report.md and its plots.
- :mod:`services.bench.oracle`: the analytic oracle baseline (no simulation).
"""
