"""Evaluation of controllers beyond falsification: the paper's RQ1 (fine-grained metrics on
random inputs, :mod:`stlfalsify.evaluation.rq1`, :mod:`stlfalsify.evaluation.metrics`) and
its tables and radar charts (:mod:`stlfalsify.evaluation.report`)."""

from stlfalsify.evaluation.metrics import METRICS, RunMetrics, Summary, evaluate_runs, summarise
from stlfalsify.evaluation.rq1 import SETUPS, RQ1Result, RQ1Setup, draw, evaluate, setup

__all__ = [
    "METRICS",
    "SETUPS",
    "RQ1Result",
    "RQ1Setup",
    "RunMetrics",
    "Summary",
    "draw",
    "evaluate",
    "evaluate_runs",
    "setup",
    "summarise",
]
