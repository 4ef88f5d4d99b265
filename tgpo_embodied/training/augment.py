"""Smaller houses for SFT: a task's scene cut down to the nodes its reference output needs plus random others.

Why: a small model first has to learn to copy, from the instruction and from its own earlier lines,
the circuit that grounding rests on, and that takes many optimiser steps. A step on a full house
(a ~1,200-token scene) costs several times one on a 20-60-node cut of it, while what the step
teaches about grounding is the same: the instruction, the objects it names among distractors, and
the output. `subsampled_task` keeps every node the reference output names (and the goal's
arguments), their ancestors up to the room, the actors with their rooms and what they hold, and fills
up to the drawn size with random other nodes (each with its ancestors); links among kept nodes stay,
so the kept nodes' lines, states and parents are exactly those of the full house. The reference
output is therefore still a correct answer: every object it names is there, where it was.

The cut is a training-time choice made per task from a seeded RNG (`SFTRunConfig.subsample_share`,
`subsample_nodes`); test and evaluation scenes are never cut.
"""

from __future__ import annotations

import dataclasses
import random
import re
from collections.abc import Iterable, Sequence

from scenes.graph import SceneGraph
from tgpo_embodied.task import Task

_WORD = re.compile(r"[A-Za-z0-9_]+")


def _ancestors(scene: SceneGraph, name: str) -> list[str]:
    """`name` and its parents up to a root (stops at a cycle or a parent outside the graph)."""
    chain, seen = [], set()
    current: str | None = name
    while current is not None and current not in seen:
        seen.add(current)
        chain.append(current)
        link = scene.parent(current)
        current = link.parent if link is not None else None
    return chain


def names_needed(task: Task) -> set[str]:
    """The scene's names that the reference output or the goal mention (words of the text that are node
    names, and names inside step names such as `Pick_up_bowl_66_from_desk_26`)."""
    nodes = {e.name for e in (*task.scene.rooms, *task.scene.furnitures, *task.scene.objects)}
    text = " ".join([task.reference_output or "", *(str(c) for c in task.goal.conditions)])
    found = set()
    for word in _WORD.findall(text):
        parts = word.split("_")
        for i in range(len(parts)):
            for j in range(i + 1, len(parts) + 1):
                candidate = "_".join(parts[i:j])
                if candidate in nodes:
                    found.add(candidate)
    return found


def subsample_scene(scene: SceneGraph, needed: Iterable[str], size: int, rng: random.Random) -> SceneGraph:
    """The scene restricted to `needed`, the actors' rooms and held objects, all their ancestors, and random
    other nodes (with their ancestors) while fewer than `size` nodes are kept. Order of every list is kept."""
    nodes = [e.name for e in (*scene.rooms, *scene.furnitures, *scene.objects)]
    known = set(nodes)
    keep: set[str] = set()

    def add(name: str) -> None:
        keep.update(n for n in _ancestors(scene, name) if n in known)

    for name in needed:
        if name in known:
            add(name)
    for actor in (*scene.agents, *scene.persons):
        for name in (actor.location, *actor.held):
            if name in known:
                add(name)
    others = [n for n in nodes if n not in keep]
    rng.shuffle(others)
    for name in others:
        if len(keep) >= size:
            break
        add(name)
    return SceneGraph(
        rooms=[e for e in scene.rooms if e.name in keep],
        furnitures=[e for e in scene.furnitures if e.name in keep],
        objects=[e for e in scene.objects if e.name in keep],
        agents=list(scene.agents), persons=list(scene.persons),
        links=[link for link in scene.links if link.child in keep and link.parent in keep],
        extra=dict(scene.extra),
    )


def subsampled_task(task: Task, size: int, rng: random.Random) -> Task:
    """The task on a cut of its scene of about `size` nodes (more when the output needs more)."""
    scene = subsample_scene(task.scene, names_needed(task), size, rng)
    return dataclasses.replace(task, scene=scene, scene_ref=None)


def subsample_tasks(tasks: Sequence[Task], share: float, nodes: tuple[int, int], seed: int) -> list[Task]:
    """Each task, with probability `share`, on a cut of its scene of a size drawn uniformly from `nodes`
    (inclusive); the rest unchanged. Deterministic in `seed`."""
    if share <= 0:
        return list(tasks)
    rng = random.Random(seed)
    out = []
    for task in tasks:
        if rng.random() < share:
            out.append(subsampled_task(task, rng.randint(nodes[0], nodes[1]), rng))
        else:
            out.append(task)
    return out


__all__ = ["names_needed", "subsample_scene", "subsample_tasks", "subsampled_task"]
