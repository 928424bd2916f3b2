"""The application on top of :mod:`pictl` and :mod:`solvers`: the ``pictl`` command and its report.

- :mod:`~solvers.app.cli`: the argument parser and ``main`` (the ``pictl`` console script);
- :mod:`~solvers.app.commands`: one handler per subcommand (pi, solve, learn, check, reproduce);
- :mod:`~solvers.app.checks`: the cross-check table shared by ``pictl check`` and the report;
- :mod:`~solvers.app.reproduce` and ``_report_*``: the paper's cases and ``report.md``;
- :mod:`~solvers.app.figures` (matplotlib), :mod:`~solvers.app.formatting`, :mod:`~solvers.app.jsonio`.

Nothing else in :mod:`solvers` imports this package.
"""
