"""Robustness studies: many offline closed-loop runs over drawn presses (``hydro-press-study``).

The pure pieces need no Dask: :mod:`.spec` (the study file and its validation), :mod:`.sampling`
(deterministic draws), :mod:`.run` (one sample), :mod:`.summary` (probabilities, intervals,
quantiles, rankings) and :mod:`.report` (report.md, figures, worst-case parameter files).  Only
:mod:`.engine` imports ``dask.distributed``; it is an optional dependency, installed with
``pip install hydro_press_control[study]``.
"""
