"""The goal reader's second look: a cross-encoder that reads the instruction and one goal's reading together.

Why a second network. The bi-encoder (`goal_scorer.GoalScorer`) turns the instruction and each goal phrase into
one vector apiece, so it cannot see which word of the instruction plays which part: on the real-house tasks
"Put the plate in the dishwasher." gave "put the plate in the dishwasher" 0.27 and "turn on the dishwasher"
0.28, and "Light the candles." preferred handing a candle over (`docs/learned-policy.md`). A cross-encoder
attends across both texts at once ("put ... in the dishwasher" against "put the plate in the dishwasher"), at the
cost of one forward pass per (instruction, goal) pair, so it only re-scores the few dozen goals the bi-encoder
found over the house's most relevant entities.

The network is the same all-MiniLM-L6-v2 from the installed package with its own LoRA adapter, reading
"instruction [SEP] goal phrase", mean-pooled, and one linear layer to a logit. A checkpoint is the adapter
(`adapter_model.safetensors`), the layer (`reranker_head.safetensors`) and `goal_reranker.json`; the reader
uses it when its folder holds one in `reranker/`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file
from torch import nn

from tgpo_embodied.policy.goal_scorer import (
    freeze_for_answering,
    fresh_adapter,
    load_adapter,
    mean_pooled,
    save_adapter,
)
from tgpo_embodied.policy.language_prior import PRIOR_ENCODER

CARD_FILE = "goal_reranker.json"
HEAD_FILE = "reranker_head.safetensors"
#: Where a goal reader keeps its re-ranker.
SUBFOLDER = "reranker"
#: Tokens of one (instruction, goal) pair; a Complex instruction is ~80 tokens, a goal reading ~40.
MAX_PAIR_TOKENS = 192


class GoalReranker(nn.Module):
    """MiniLM + LoRA reading (instruction, goal phrase) pairs, and a linear layer to a logit."""

    def __init__(self, encoder: Any, tokenizer: Any) -> None:
        super().__init__()
        self.encoder = encoder
        self.tokenizer = tokenizer
        self.head = nn.Linear(encoder.config.hidden_size, 1)
        #: Whether `logits` runs in bfloat16 (frozen, on a CPU with native bf16; see `goal_scorer.native_bf16`).
        self.bf16 = False

    @classmethod
    def fresh(cls, rank: int = 16, alpha: int = 32, dropout: float = 0.05) -> GoalReranker:
        """The pretrained encoder with a new adapter and head: what training starts from."""
        return cls(*fresh_adapter(rank, alpha, dropout))

    @classmethod
    def load(cls, folder: str | Path, *, trainable: bool = False) -> GoalReranker:
        """A saved re-ranker; frozen (adapter folded in, bf16 where native) unless `trainable`."""
        folder = Path(folder)
        tokenizer, encoder = load_adapter(folder, trainable)
        model = cls(encoder, tokenizer)
        model.head.load_state_dict(load_file(str(folder / HEAD_FILE)))
        if not trainable:
            freeze_for_answering(model)
        return model

    def save(self, folder: str | Path, card: dict[str, Any]) -> None:
        """Adapter, head and card into `folder` (created); safetensors only."""
        folder = save_adapter(self.encoder, folder)
        save_file({k: v.detach().clone().contiguous() for k, v in self.head.state_dict().items()},
                  str(folder / HEAD_FILE))
        (folder / CARD_FILE).write_text(json.dumps({"encoder": PRIOR_ENCODER, **card}, indent=2) + "\n")

    def logits(self, instructions: Sequence[str], phrases: Sequence[str], batch_size: int = 32) -> torch.Tensor:
        """The logit of each (instructions[i], phrases[i]) pair: [len(phrases)] (gradients flow when training)."""
        if not phrases:
            return torch.zeros(0)
        parts = []
        for start in range(0, len(phrases), batch_size):
            batch = self.tokenizer(list(instructions[start:start + batch_size]),
                                   list(phrases[start:start + batch_size]), padding=True, truncation="longest_first",
                                   max_length=MAX_PAIR_TOKENS, return_tensors="pt")
            parts.append(self.head(mean_pooled(self.encoder, batch, self.bf16)).squeeze(-1))
        return torch.cat(parts)


def has_reranker(reader_folder: str | Path) -> bool:
    """Whether a goal reader's folder holds a re-ranker."""
    return (Path(reader_folder) / SUBFOLDER / CARD_FILE).is_file()


__all__ = ["CARD_FILE", "SUBFOLDER", "GoalReranker", "has_reranker"]
