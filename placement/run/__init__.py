"""The run: its configuration and the entry points that carry one out.

- :mod:`placement.run.config`: :class:`~placement.run.config.RunConfig`, the search problem
  and the strategy, composed with the sections of :mod:`placement.sections`;
- :mod:`placement.run.runfile`: run files (TOML) read, written and overridden field by field;
- :mod:`placement.run.api`: ``select_sensors``, ``run``, ``prepare``, ``stability``,
  ``load_dataset``, the composition root.

This floor sits above the evaluations (:mod:`placement.evaluation`), which receive a run and
never build one, and below the deployment room and the command line.  The first paths,
``placement.api``, ``placement.config`` and ``placement.runfile``, are these modules.
"""
