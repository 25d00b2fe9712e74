"""One exception hierarchy for every error a user can cause.

The CLI catches :class:`VSVIOError` once, prints its message as one line and exits with
code 2. Messages name the file (and line, where there is one) and say what is wrong.
"""

from __future__ import annotations


class VSVIOError(Exception):
    """Base class of every user-facing vsvio error."""


class TrajectoryFormatError(VSVIOError):
    """A pose file is malformed: wrong columns, non-finite numbers, not a rotation, empty."""


class MetricError(VSVIOError):
    """Inputs to a metric do not fit together (lengths differ, too short)."""


class DataError(VSVIOError):
    """A dataset on disk is missing files or is inconsistent."""


class SimulationError(VSVIOError):
    """Bad simulator arguments, or a refused overwrite."""


class ConfigError(VSVIOError):
    """An unknown config key, a wrong type or an invalid value."""


class ModelError(VSVIOError):
    """Bad model arguments: shapes, selection strings, presets."""


class CheckpointError(VSVIOError):
    """A checkpoint that cannot be read safely or does not fit the model."""


class TrainingError(VSVIOError):
    """A training run that cannot start or resume."""


class EvaluationError(VSVIOError):
    """An evaluation whose methods, sequences or data do not fit."""


class PlotError(VSVIOError):
    """Arrays handed to a figure do not fit together (lengths, one value per frame gap)."""


class DemoError(VSVIOError):
    """A demo folder that is not the demo's to replace, or a run that produced no usage."""


class Interrupted(KeyboardInterrupt):
    """Ctrl-C in a long command, with a message saying what was kept and how to go on.

    A :class:`KeyboardInterrupt`, so that library callers see the interrupt they caused;
    the CLI prints the message as one line and exits with code 130.
    """
