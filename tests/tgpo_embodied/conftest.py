"""Fixtures of the learned-policy tests: the example scene, its reference output and a small tokenizer trained on
them (module scope, as each test module trains its own models over them; a module may override any of them)."""

from __future__ import annotations

from pathlib import Path

import pytest

from scenes.graph import SceneGraph
from scenes.reader import load_scene
from tgpo_embodied.policy.models import train_tokenizer
from tgpo_embodied.policy.prompt import corpus_texts

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE_SCENE = ROOT / "examples" / "coffee_scene.json"
EXAMPLE_OUTPUT = ROOT / "examples" / "coffee_output.txt"
INSTRUCTION = "Bring my book and glasses, make me a coffee, and give me some light."


@pytest.fixture(scope="module")
def scene() -> SceneGraph:
    return load_scene(EXAMPLE_SCENE)


@pytest.fixture(scope="module")
def reference() -> str:
    return EXAMPLE_OUTPUT.read_text(encoding="utf-8")


@pytest.fixture(scope="module")
def tokenizer(scene, reference):
    return train_tokenizer(corpus_texts([(INSTRUCTION, scene, reference)]), vocab_size=800)
