"""`in_contact`, the contact query every guard and grasp check asks: symmetric and strict about
names on every engine, and on MuJoCo and SAPIEN (whose queries take shortcuts) the same answer
as the plain formula at every sampled state of random episodes, the moving hand, held objects
and a door's links included."""

from __future__ import annotations

import numpy as np
import pytest

from policies.random import RandomPolicy
from sgmp_bench.env import SgmpEnv
from tests.conftest import BACKENDS


def _groups(env) -> list[str]:
    scene = env.scene
    names = ["hand", "left_pad", "right_pad", "table"]
    names += sorted({scene.static_group(b.name) for b in scene.static_boxes()} - {"table"})
    names += [o.name for o in scene.objects] + [a.name for a in scene.articulations]
    return names + [link.name for a in scene.articulations for link in a.links]


@pytest.mark.parametrize("backend", BACKENDS)
def test_contact_queries_are_symmetric_and_name_unknown_groups(backend):
    env = SgmpEnv("DoubleBin-v0", backend)
    try:
        obs, _ = env.reset(seed=3)
        pol = RandomPolicy(3)
        names, seen = _groups(env), set()
        for _ in range(4):
            obs, _, term, trunc, _ = env.step(pol.act(obs, env))
            for a in names:
                for b in names:
                    ab = env.backend.in_contact(a, b)
                    assert ab == env.backend.in_contact(b, a), (a, b)
                    if ab:
                        seen.add(frozenset((a, b)))
            if term or trunc:
                obs, _ = env.reset(seed=4)
        world = {env.scene.static_group(b.name) for b in env.scene.static_boxes()}
        assert any("object" in p and p & world for p in seen)  # it rested on the table or a bin
        with pytest.raises(KeyError, match="no body group 'tabel'"):
            env.backend.in_contact("object", "tabel")
    finally:
        env.close()


def _mujoco_formula(b, x: str, y: str) -> bool:
    """Whether a contact joins groups x and y, by the groups' geom masks."""
    k = b.data.ncon
    g1, g2 = b.data.contact.geom[:k, 0], b.data.contact.geom[:k, 1]
    mx, my = b._group_masks[x], b._group_masks[y]
    return bool(np.any((mx[g1] & my[g2]) | (mx[g2] & my[g1])))


def _sapien_formula(b, x: str, y: str) -> bool:
    """The same by the contacts' entity names, read from the engine every time."""
    gx, gy = b._group[x], b._group[y]
    for c in b.s.get_contacts():
        n0, n1 = c.bodies[0].entity.name, c.bodies[1].entity.name
        if (n0 in gx and n1 in gy) or (n0 in gy and n1 in gx):
            if any(pt.separation <= b.scene.physics.contact_margin for pt in c.points):
                return True
    return False


@pytest.mark.parametrize("task", ["DoubleBin-v0", "Door-v0"])
@pytest.mark.parametrize(
    ("backend", "formula"), [("mujoco", _mujoco_formula), ("sapien", _sapien_formula)]
)
def test_the_contact_query_is_the_reference_formula(backend, formula, task):
    """MuJoCo's query loops over the contacts' geom pairs with sets; SAPIEN's keeps each
    contact body's entity name once read: both answer as the plain formula at every 20th servo
    update of random episodes (and SAPIEN's names stay one per body)."""
    env = SgmpEnv(task, backend)
    b = env.backend
    names = _groups(env)
    checked, touching = [0], set()
    step = b.step

    def checked_step(n: int = 1) -> None:
        step(n)
        checked[0] += 1
        if checked[0] % 20:
            return
        for x in names:
            for y in names:
                want = formula(b, x, y)
                assert b.in_contact(x, y) == want, (x, y)
                if want:
                    touching.add(frozenset((x, y)))

    b.step = checked_step
    try:
        pol = RandomPolicy(0)
        for seed in range(2):
            obs, _ = env.reset(seed=seed)
            for _ in range(5):
                obs, _, term, trunc, _ = env.step(pol.act(obs, env))
                if term or trunc:
                    break
        assert checked[0] >= 200
        assert any("hand" in p or "left_pad" in p for p in touching)  # the hand touched something
        if backend == "sapien":
            assert len(b._body_name) <= len(b.s.entities)
    finally:
        b.step = step
        env.close()
