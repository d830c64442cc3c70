"""Grasped-state estimation, written once for every backend (paper, Appendix: grasped state).

An object counts as grasped when both inner finger pads touch it, OR when its frame is higher
above the table (z = 0) than twice its largest dimension: contact detection misses some corner
grasps, and nothing but the hand can hold an object that high.
"""

from __future__ import annotations

from sgmp_bench.backend import Backend
from sgmp_bench.spec import ObjectSpec


def pads_touch(backend: Backend, object_name: str) -> bool:
    """Both inner pads are in contact with the object."""
    return backend.in_contact("left_pad", object_name) and backend.in_contact(
        "right_pad", object_name
    )


def is_grasped(backend: Backend, obj: ObjectSpec) -> bool:
    """The grasped state of `obj` under the paper's two conditions."""
    if pads_touch(backend, obj.name):
        return True
    pos, _ = backend.get_object_pose(obj.name)
    return float(pos[2]) > 2.0 * obj.max_dimension
