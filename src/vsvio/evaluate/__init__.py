"""Evaluation: stream methods over sequences and seeds, score, write, plot and report.

The package's modules, in the order the pipeline uses them:

- :mod:`~vsvio.evaluate.methods`: ``NAME=CKPT[:SELECTION]`` methods and their names;
- :mod:`~vsvio.evaluate.plan`: the runs to make, matched random/regular baselines included;
- :mod:`~vsvio.evaluate.stream`: one sequence through :class:`~vsvio.inference.StreamingVIO`
  (:func:`run_sequence`, also used by training validation);
- :mod:`~vsvio.evaluate.score`: the report's numbers for one run;
- :mod:`~vsvio.evaluate.run_files`: one run's pose, decision and metric files;
- :mod:`~vsvio.evaluate.figures`: which figures a report holds;
- :mod:`~vsvio.evaluate.pipeline`: :func:`evaluate_methods`, the recipe.
"""

from __future__ import annotations

from vsvio.evaluate.methods import (
    DEFAULT_SELECTION,
    is_adaptive,
    is_deterministic,
    method_label,
    method_slug,
    normalize_methods,
    parse_method,
)
from vsvio.evaluate.pipeline import evaluate_methods, load_dataset
from vsvio.evaluate.run_files import write_run_files
from vsvio.evaluate.score import run_gflops, run_row
from vsvio.evaluate.stream import SequenceRun, run_sequence

__all__ = [
    "DEFAULT_SELECTION",
    "SequenceRun",
    "evaluate_methods",
    "is_adaptive",
    "is_deterministic",
    "load_dataset",
    "method_label",
    "method_slug",
    "normalize_methods",
    "parse_method",
    "run_gflops",
    "run_row",
    "run_sequence",
    "write_run_files",
]
