"""Training the goal reader: which of a house's entities and goal literals an instruction asks for.

Labels come from the training tasks' goal specifications and reference outputs, never from the test splits:
a literal of the goal is a positive; where the goal allows alternatives (`any-of`), the one the reference
output realised is the positive and the others are neither positive nor negative (asking for another book
would be as right). Negatives are drawn from the same house: entities that share a word with the
instruction or a type with a positive (the hard ones), others at random, and the literals the house offers
over the positive entities and a few others (another predicate, another destination). Half of the
instructions are paraphrased with the WordNet table, as in SFT.

The loss is binary cross-entropy on each phrase's logit (`goal_scorer.GoalScorer.logits`). Training saves a
checkpoint every `save_every` steps, the optimizer and RNG state with it (safetensors and JSON), and
`resume=True` continues from the last one.
"""

from __future__ import annotations

import json
import math
import random
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from planner.atoms import Literal
from planner.goals import AllOf, AnyOf, Condition
from planner.policy_output import parse_policy_output
from tgpo_embodied.policy.candidate_choice import GOAL_PHRASES, NEGATED_GOAL_PHRASES, type_words
from tgpo_embodied.policy.goal_candidates import SceneEntities, literal_entities, literals_for, scene_entities
from tgpo_embodied.policy.goal_reranker import GoalReranker
from tgpo_embodied.policy.goal_scorer import GoalScorer, native_bf16, phrase_text
from tgpo_embodied.task import Task, write_json_atomic, write_text_atomic
from tgpo_embodied.training.state_io import optimizer_from_flat, optimizer_to_flat, rng_restore, rng_snapshot

_WORD = re.compile(r"[a-z]+")


@dataclass(frozen=True)
class ReaderExample:
    """One instruction's phrases with their labels (1 positive, 0 negative)."""

    instruction: str
    entity_texts: tuple[str, ...]
    entity_labels: tuple[float, ...]
    goal_texts: tuple[str, ...]
    goal_labels: tuple[float, ...]


@dataclass(frozen=True)
class ReaderTrainConfig:
    steps: int = 800
    batch_tasks: int = 4
    learning_rate: float = 5e-4
    warmup_steps: int = 30
    entity_negatives: int = 8
    goal_negatives: int = 10
    paraphrase_share: float = 0.5
    paraphrase_rate: float = 0.15
    save_every: int = 50
    seed: int = 0
    lora_rank: int = 16
    #: What is trained: "scorer" (the bi-encoder of entities and goals) or "reranker" (the cross-encoder that
    #: re-scores the goals the scorer found; `policy/goal_reranker.py`).
    stage: str = "scorer"
    #: Run the encoder in bfloat16 autocast where the CPU has native bf16 (about 2x faster steps; the shipped
    #: scorer was trained without it).
    bf16: bool = False
    #: Share of the tasks (of at most PLAIN_MAX_GOALS goals) whose instruction is replaced by a plain request
    #: for its goals (`plain_request`: "Put the bread in the refrigerator."), the way people give commands.
    plain_share: float = 0.0


#: Goals a plain request is written for at most (longer ones read as lists, not as requests).
PLAIN_MAX_GOALS = 3
_OPENERS = ("", "", "Please ", "Can you ", "Could you ", "I need you to ", "Go ")


def goal_labels(task: Task) -> tuple[list[Literal], set[str]]:
    """(positive literals, literals to leave out of the negatives) of a training task; see the module doc."""
    realised: set[str] = set()
    if task.reference_output:
        parsed = parse_policy_output(task.reference_output)
        if parsed.output is not None:
            realised = {str(lit) for sub in parsed.output.subgoals for lit in sub.goal}
    positives: list[Literal] = []
    ignored: set[str] = set()

    def literals(c: Condition) -> list[Literal]:
        return [c] if isinstance(c, Literal) else [x for m in c.members for x in literals(m)]

    def walk(c: Condition, optional: bool) -> None:
        if isinstance(c, Literal):
            if not optional or str(c) in realised:
                positives.append(c)
            else:
                ignored.add(str(c))
        elif isinstance(c, AnyOf):
            for m in c.members:
                walk(m, True)
        elif isinstance(c, AllOf):
            chosen = not optional or any(str(x) in realised for x in literals(c))
            for m in c.members:
                walk(m, not chosen)
    for condition in task.goal.conditions:
        walk(condition, False)
    return list(dict.fromkeys(positives)), ignored


def make_example(task: Task, rng: random.Random, config: ReaderTrainConfig,
                 scene: SceneEntities | None = None, instruction: str | None = None) -> ReaderExample | None:
    """The labelled phrases of one task (None when its goal names nothing the reader scores)."""
    scene = scene or scene_entities(task.scene)
    positives, ignored = goal_labels(task)
    pos_names = literal_entities(positives, scene)
    if not pos_names:
        return None
    ignored_names = _names_in(ignored, scene) - pos_names
    text = instruction or task.instruction
    words = set(_WORD.findall(text.lower()))
    pos_words = {scene.by_name()[n].words for n in pos_names}
    others = [e for e in scene.entities if e.name not in pos_names and e.name not in ignored_names]
    hard = [e for e in others if words & set(e.words.split()) or e.words in pos_words]
    easy = [e for e in others if e not in hard]
    k_hard = min(len(hard), config.entity_negatives // 2)
    negatives = rng.sample(hard, k_hard) + rng.sample(easy, min(len(easy), config.entity_negatives - k_hard))
    index = scene.by_name()
    entity_texts = [phrase_text("entity", index[n].phrase) for n in sorted(pos_names)]
    entity_texts += [phrase_text("entity", e.phrase) for e in negatives]
    entity_labels = [1.0] * len(pos_names) + [0.0] * len(negatives)

    pool_names = sorted(pos_names) + [e.name for e in negatives[:4]]
    positive_texts = {str(p) for p in positives}
    candidates = literals_for(pool_names, scene)
    near = [c for c in candidates if c.text not in positive_texts and c.text not in ignored
            and set(c.entities) <= pos_names]
    far = [c for c in candidates if c.text not in positive_texts and c.text not in ignored
           and not set(c.entities) <= pos_names]
    k_near = min(len(near), config.goal_negatives * 2 // 3)
    goal_neg = rng.sample(near, k_near) + rng.sample(far, min(len(far), config.goal_negatives - k_near))
    by_text = {c.text: c for c in candidates}
    goal_pos = [by_text[p] for p in positive_texts if p in by_text]
    goal_texts = [phrase_text("goal", c.phrase) for c in (*goal_pos, *goal_neg)]
    goal_labels_ = [1.0] * len(goal_pos) + [0.0] * len(goal_neg)
    return ReaderExample(text, tuple(entity_texts), tuple(entity_labels), tuple(goal_texts), tuple(goal_labels_))


def _short_words(words: str) -> str:
    """How people name a thing in a hurry: its head noun ("cooking pot" -> "pot", "loaf of bread" -> "bread")."""
    parts = words.split()
    return parts[-1] if parts else words


def plain_request(positives: Sequence[Literal], rng: random.Random) -> str | None:
    """A short command for `positives` in the words of `candidate_choice.GOAL_PHRASES`, things named by their
    type words or, half the time, by their head noun, with a random opener: "Can you put the bread in the
    refrigerator and turn on the oven?". None for more than PLAIN_MAX_GOALS goals or a goal without a reading.
    Why: the generated instructions name things with their places and wrap them in long sentences, and a
    reader trained only on those under-scores the bare command a person types first (`docs/learned-policy.md`)."""
    asked = [lit for lit in positives if lit.atom[0] != "holding"]
    if not asked or len(asked) > PLAIN_MAX_GOALS:
        return None
    short = rng.random() < 0.5
    phrases = []
    for lit in asked:
        template = (GOAL_PHRASES if lit.positive else NEGATED_GOAL_PHRASES).get(lit.atom[0])
        if template is None:
            return None
        words = [type_words(a) for a in lit.atom[1:]]
        phrases.append(template.format(*[_short_words(w) if short else w for w in words], "", ""))
    body = phrases[0] if len(phrases) == 1 else ", ".join(phrases[:-1]) + " and " + phrases[-1]
    opener = rng.choice(_OPENERS)
    if opener == "Go " and not body.startswith(("put", "give")):
        opener = ""
    text = opener + body
    text = text[0].upper() + text[1:]
    return text + ("?" if opener.startswith(("Can", "Could")) else rng.choice((".", ".", ", please.", "!")))


def _names_in(literal_texts: set[str], scene: SceneEntities) -> set[str]:
    index = scene.by_name()
    return {tok for t in literal_texts for tok in t.replace("(", " ").replace(")", " ").split() if tok in index}


def batch_loss(model: GoalScorer, examples: Sequence[ReaderExample]) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean BCE over every labelled phrase of the batch, entities and goals weighted alike; with the
    batch's accuracy at 0.5 for the log."""
    queries = model.embed([e.instruction for e in examples])
    texts = [t for e in examples for t in (*e.entity_texts, *e.goal_texts)]
    vectors = model.embed(texts)
    losses, correct, total, at = [], 0, 0, 0
    for i, ex in enumerate(examples):
        for kind, n, labels in (("entity", len(ex.entity_texts), ex.entity_labels),
                                ("goal", len(ex.goal_texts), ex.goal_labels)):
            if n == 0:
                continue
            logits = model.logits(queries[i], vectors[at:at + n], kind)
            target = torch.tensor(labels)
            losses.append(torch.nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="sum"))
            correct += int(((logits > 0).float() == target).sum())
            total += n
            at += n
    loss = torch.stack(losses).sum() / max(total, 1)
    return loss, {"accuracy": correct / max(total, 1)}


def reranker_batch_loss(model: GoalReranker,
                        examples: Sequence[ReaderExample]) -> tuple[torch.Tensor, dict[str, float]]:
    """Mean BCE over every labelled (instruction, goal phrase) pair of the batch, with the accuracy at 0.5. The
    re-ranker reads goals only: entities are the scorer's first stage."""
    instructions = [e.instruction for e in examples for _ in e.goal_texts]
    phrases = [t for e in examples for t in e.goal_texts]
    target = torch.tensor([y for e in examples for y in e.goal_labels])
    logits = model.logits(instructions, phrases)
    loss = torch.nn.functional.binary_cross_entropy_with_logits(logits, target)
    return loss, {"accuracy": float(((logits > 0).float() == target).float().mean())}


STAGES: dict[str, tuple[Any, Callable[..., tuple[torch.Tensor, dict[str, float]]]]] = {
    "scorer": (GoalScorer, batch_loss),
    "reranker": (GoalReranker, reranker_batch_loss),
}


def train_goal_reader(tasks: Sequence[Task], out: str | Path, config: ReaderTrainConfig, *, resume: bool = False,
                      progress: Callable[[int, int, float], None] | None = None, command: str | None = None,
                      data: str | None = None) -> Path:
    """Train `config.stage` (STAGES) and save `out/final`; checkpoints in `out/checkpoint-N`, a log in
    `out/log.jsonl`. `command` and `data` go into every card (how it was made)."""
    if config.stage not in STAGES:
        raise ValueError(f"unknown goal-reader stage {config.stage!r}: one of {', '.join(STAGES)}")
    model_class, loss_of = STAGES[config.stage]
    made = {"command": command, "data": data, "train_tasks": len(tasks)}
    from tgpo_embodied.data.lexicon import load_table
    from tgpo_embodied.training.paraphrase import paraphrase, scene_words

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    table = load_table()
    start = 0
    last = _last_checkpoint(out) if resume else None
    model = model_class.load(last, trainable=True) if last else model_class.fresh(rank=config.lora_rank)
    model.bf16 = config.bf16 and native_bf16()
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(params, lr=config.learning_rate, weight_decay=0.01)
    rng = random.Random(config.seed)
    if last is not None:
        state = json.loads((last / "trainer_state.json").read_text())
        start = state["step"]
        optimizer.load_state_dict(optimizer_from_flat(load_file(str(last / "optimizer.safetensors")),
                                                      state["optimizer"]))
        rng.setstate(_tuple_state(state["rng"]))
        rng_restore(load_file(str(last / "rng.safetensors")), state["torch_rng"])
    scenes: dict[int, SceneEntities] = {}
    model.train()
    log_path = out / "log.jsonl"
    if log_path.is_file():   # steps logged after the checkpoint resumed from are done again: drop them
        kept = [line for line in log_path.read_text().splitlines() if line.strip()
                and json.loads(line).get("step", 0) <= start]
        write_text_atomic(log_path, [line + "\n" for line in kept])
    log = log_path.open("a")
    order: list[int] = []
    t0 = time.time()
    for step in range(start, config.steps):
        lr = config.learning_rate * min(1.0, (step + 1) / config.warmup_steps) * \
            0.5 * (1 + math.cos(math.pi * step / config.steps))
        for group in optimizer.param_groups:
            group["lr"] = lr
        batch: list[ReaderExample] = []
        while len(batch) < config.batch_tasks:
            if not order:
                order = list(range(len(tasks)))
                rng.shuffle(order)
            task = tasks[order.pop()]
            scene = scenes.setdefault(id(task.scene), scene_entities(task.scene))
            text = task.instruction
            if config.plain_share and rng.random() < config.plain_share:
                text = plain_request(goal_labels(task)[0], rng) or text
            if rng.random() < config.paraphrase_share:
                text = paraphrase(text, table, config.paraphrase_rate, rng, scene_words(task))
            example = make_example(task, rng, config, scene, text)
            if example is not None:
                batch.append(example)
        loss, stats = loss_of(model, batch)
        optimizer.zero_grad()
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 1.0)
        optimizer.step()
        log.write(json.dumps({"step": step + 1, "loss": round(loss.item(), 5), "lr": lr,
                              "accuracy": round(stats["accuracy"], 4), "elapsed_s": round(time.time() - t0, 1)})
                  + "\n")
        log.flush()
        if progress is not None:
            progress(step + 1, config.steps, loss.item())
        if (step + 1) % config.save_every == 0 or step + 1 == config.steps:
            _save_checkpoint(out / f"checkpoint-{step + 1}", model, optimizer, rng, step + 1, config, made)
    log.close()
    final = out / "final"
    model.save(final, {"steps": config.steps, "config": asdict(config), **made})
    return final


def _save_checkpoint(folder: Path, model: GoalScorer | GoalReranker, optimizer: torch.optim.Optimizer,
                     rng: random.Random, step: int, config: ReaderTrainConfig, made: dict[str, Any]) -> None:
    tmp = folder.with_name(folder.name + ".tmp")
    model.save(tmp, {"steps": step, "config": asdict(config), **made})
    tensors, meta = optimizer_to_flat(optimizer.state_dict())
    save_file(tensors, str(tmp / "optimizer.safetensors"))
    rng_tensors, rng_meta = rng_snapshot()
    save_file(rng_tensors, str(tmp / "rng.safetensors"))
    write_json_atomic(tmp / "trainer_state.json", {"step": step, "optimizer": meta, "rng": rng.getstate(),
                                                    "torch_rng": rng_meta})
    if folder.exists():
        import shutil

        shutil.rmtree(folder)
    tmp.rename(folder)


def _last_checkpoint(out: Path) -> Path | None:
    found = sorted((int(p.name.split("-")[1]), p) for p in out.glob("checkpoint-*")
                   if p.name.split("-")[1].isdigit() and (p / "trainer_state.json").is_file())
    return found[-1][1] if found else None


def _tuple_state(state: Any) -> Any:
    return tuple(_tuple_state(x) for x in state) if isinstance(state, list) else state


__all__ = ["STAGES", "ReaderExample", "ReaderTrainConfig", "batch_loss", "goal_labels", "make_example",
           "plain_request", "reranker_batch_loss", "train_goal_reader"]
