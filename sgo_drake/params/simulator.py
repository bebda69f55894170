"""Drake's ``SimulatorConfig`` as a parameter: its fields in the installed Drake, copies."""

from __future__ import annotations

import copy

from pydrake.systems.analysis import SimulatorConfig


def simulator_config_fields() -> tuple:
    """The field names of Drake's ``SimulatorConfig`` in the installed Drake.

    Read from the struct's own ``__fields__`` (the serialisation list pydrake publishes),
    never listed by hand: the fields differ between releases (``publish_every_time_step``
    was removed in Drake 1.54).
    """
    return tuple(f.name for f in SimulatorConfig.__fields__)


def copy_simulator_config(config: SimulatorConfig) -> SimulatorConfig:
    """An independent copy of ``config`` with every field the installed Drake has."""
    return copy.deepcopy(config)
