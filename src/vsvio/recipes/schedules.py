"""The named training schedules the recipes use: ``--set`` overrides over a run preset.

Each lives in ``vsvio/presets/schedules/<name>.yaml`` (its ``overrides``, after those of the
``base`` schedule it may name), so a schedule has one home: the demo's scales
(:mod:`vsvio.recipes.demo`), the shipped models' (``bench/sim_models``) and the KITTI-sim
benchmark's (``bench/kitti_sim``) name theirs.
"""

from __future__ import annotations

from vsvio.config import read_preset
from vsvio.errors import ConfigError

#: The package folder of the schedules.
SCHEDULES = "presets/schedules"


def schedule_overrides(name: str) -> tuple[str, ...]:
    """The ``--set`` overrides of the schedule ``vsvio/presets/schedules/<name>.yaml``: those
    of its ``base`` schedule first (where it names one), then its own ``overrides``.

    Raises:
        ConfigError: an unknown schedule, or one whose ``overrides`` are not ``KEY=VALUE``
            strings.
    """
    source, raw = read_preset(name, SCHEDULES)
    own = raw.get("overrides") or []
    if not isinstance(own, list) or not all(isinstance(o, str) and "=" in o for o in own):
        raise ConfigError(f"{source}: overrides must be a list of KEY=VALUE strings")
    base = raw.get("base")
    return (*(schedule_overrides(str(base)) if base else ()), *own)
