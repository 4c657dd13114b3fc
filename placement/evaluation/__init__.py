"""What is done with a search's answer: verification by retraining (:mod:`.verify`), selection
stability over resampled subjects (:mod:`.stability`), near-best placements and sensitivity to
the surrogate (:mod:`.near_best`), and the error against k (:mod:`.nested`).

Each module receives the run's sections (:mod:`placement.run.config`) and the scorers; none
imports another (the import contract says so).
"""
