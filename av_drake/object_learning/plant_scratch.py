"""A scratch plant context in a cache entry, for forward kinematics inside a system.

The pattern of ``CameraDiffIK`` (motion/camera_diff_ik.py): the context lives in the
system's Context (a cache entry that is allocated once and never invalidated), not on the
system, so several Contexts of one diagram never share it.
"""

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import ValueProducer


def declare_scratch_plant_context(system, plant):
    """Declare on ``system`` a cache entry holding a context of ``plant``; return the entry."""
    return system.DeclareCacheEntry(
        description="scratch plant context",
        value_producer=ValueProducer(allocate=lambda: AbstractValue.Make(plant.CreateDefaultContext()),
                                     calc=lambda c, v: None),
        prerequisites_of_calc={system.nothing_ticket()})
