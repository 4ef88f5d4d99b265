"""Trainer checkpoints without pickles: optimizer, scheduler and RNG states as safetensors + JSON.

`transformers.Trainer` writes `optimizer.pt`, `scheduler.pt`, `rng_state*.pth` and
`training_args.bin` with `torch.save`. `SafeStateMixin` replaces them (plain data-parallel /
single-process runs) by `optimizer.safetensors` + `optimizer.json`, `scheduler.json`,
`rng_state_<rank>.safetensors` + `.json` and `training_args.json`, and reads them back on resume,
so a checkpoint folder holds no pickled file. Sharded setups (DeepSpeed, FSDP) keep their own format.
"""

from __future__ import annotations

import json
import os
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

OPTIMIZER_TENSORS, OPTIMIZER_META = "optimizer.safetensors", "optimizer.json"
SCHEDULER_META = "scheduler.json"
ARGS_JSON = "training_args.json"
PICKLED = ("optimizer.pt", "scheduler.pt", "training_args.bin", "rng_state.pth")


def optimizer_to_flat(state: dict[str, Any]) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """An optimizer `state_dict()` as (tensors, JSON metadata)."""
    tensors: dict[str, torch.Tensor] = {}
    scalars: dict[str, dict[str, Any]] = {}
    for index, per_param in state["state"].items():
        for key, value in per_param.items():
            if isinstance(value, torch.Tensor):
                tensors[f"{index}.{key}"] = value.detach().cpu().contiguous()
            else:
                scalars.setdefault(str(index), {})[key] = value
    return tensors, {"param_groups": state["param_groups"], "scalars": scalars,
                     "indices": [str(i) for i in state["state"]]}


def optimizer_from_flat(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {int(i): dict(meta["scalars"].get(i, {})) for i in meta["indices"]}
    for name, value in tensors.items():
        index, key = name.split(".", 1)
        state[int(index)][key] = value
    return {"state": state, "param_groups": meta["param_groups"]}


def rng_snapshot() -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    np_state = np.random.get_state()
    tensors = {"cpu": torch.random.get_rng_state(), "numpy_keys": torch.from_numpy(np_state[1].astype(np.int64))}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        for k, s in enumerate(torch.cuda.random.get_rng_state_all()):
            tensors[f"cuda.{k}"] = s
    meta = {"python": random.getstate(), "numpy": [np_state[0], int(np_state[2]), int(np_state[3]), float(np_state[4])]}
    return tensors, meta


def rng_restore(tensors: dict[str, torch.Tensor], meta: dict[str, Any]) -> None:
    version, internal, gauss = meta["python"]
    random.setstate((version, tuple(internal), gauss))
    name, pos, has_gauss, cached = meta["numpy"]
    np.random.set_state((name, tensors["numpy_keys"].numpy().astype(np.uint32), pos, has_gauss, cached))
    torch.random.set_rng_state(tensors["cpu"])
    cuda = [tensors[k] for k in sorted((k for k in tensors if k.startswith("cuda.")), key=lambda k: int(k[5:]))]
    if cuda and torch.cuda.is_available():
        torch.cuda.random.set_rng_state_all(cuda[: torch.cuda.device_count()])


def _write_json(path: Path, data: Any) -> None:
    path.write_text(json.dumps(data, indent=1, default=str) + "\n", encoding="utf-8")


class SafeStateMixin:
    """Mix into a `transformers.Trainer` subclass (before it in the bases)."""

    def _sharded(self) -> bool:
        return bool(getattr(self, "is_deepspeed_enabled", False) or getattr(self, "is_fsdp_enabled", False))

    def _save(self, output_dir: str | None = None, state_dict: dict | None = None) -> None:
        super()._save(output_dir, state_dict)  # type: ignore[misc]
        out = Path(output_dir if output_dir is not None else self.args.output_dir)  # type: ignore[attr-defined]
        if self.args.should_save:  # type: ignore[attr-defined]
            (out / "training_args.bin").unlink(missing_ok=True)
            _write_json(out / ARGS_JSON, self.args.to_dict())  # type: ignore[attr-defined]

    def _save_optimizer_and_scheduler(self, output_dir: str) -> None:
        if self._sharded():
            return super()._save_optimizer_and_scheduler(output_dir)  # type: ignore[misc]
        if not self.args.should_save:  # type: ignore[attr-defined]
            return None
        out = Path(output_dir)
        tensors, meta = optimizer_to_flat(self.optimizer.state_dict())  # type: ignore[attr-defined]
        save_file(tensors, str(out / OPTIMIZER_TENSORS))
        _write_json(out / OPTIMIZER_META, meta)
        _write_json(out / SCHEDULER_META, self.lr_scheduler.state_dict())  # type: ignore[attr-defined]
        return None

    def _load_optimizer_and_scheduler(self, checkpoint: str | None) -> None:
        if checkpoint is None or not (Path(checkpoint) / OPTIMIZER_META).is_file():
            return super()._load_optimizer_and_scheduler(checkpoint)  # type: ignore[misc]
        path = Path(checkpoint)
        meta = json.loads((path / OPTIMIZER_META).read_text(encoding="utf-8"))
        self.optimizer.load_state_dict(optimizer_from_flat(load_file(str(path / OPTIMIZER_TENSORS)), meta))  # type: ignore[attr-defined]
        self.lr_scheduler.load_state_dict(json.loads((path / SCHEDULER_META).read_text(encoding="utf-8")))  # type: ignore[attr-defined]
        return None

    def _save_rng_state(self, output_dir: str) -> None:
        tensors, meta = rng_snapshot()
        rank = self.args.process_index  # type: ignore[attr-defined]
        save_file(tensors, os.path.join(output_dir, f"rng_state_{rank}.safetensors"))
        _write_json(Path(output_dir) / f"rng_state_{rank}.json", meta)

    def _load_rng_state(self, checkpoint: str | None) -> None:
        if checkpoint is None:
            return
        rank = self.args.process_index  # type: ignore[attr-defined]
        path = Path(checkpoint) / f"rng_state_{rank}.safetensors"
        if not path.is_file():
            return super()._load_rng_state(checkpoint)  # type: ignore[misc]
        meta = json.loads(path.with_suffix(".json").read_text(encoding="utf-8"))
        rng_restore(load_file(str(path)), meta)


__all__ = ["PICKLED", "SafeStateMixin", "optimizer_from_flat", "optimizer_to_flat", "rng_restore", "rng_snapshot"]
