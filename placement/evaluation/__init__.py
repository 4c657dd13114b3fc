"""What is done with a search's answer: verification by retraining (:mod:`.verify`), selection
stability over resampled subjects (:mod:`.stability`), near-best placements and sensitivity to
the surrogate (:mod:`.near_best`), and the error against k (:mod:`.nested`), with the paired
statistics they share (:mod:`.stats`).

Each module receives the run's sections (:mod:`placement.sections`; a run is handed down from
:mod:`placement.run`, never built here) and the scorers; none of the four imports another
(the import contract says so).
"""
