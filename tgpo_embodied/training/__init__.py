"""Training of the subgoal policy (DESIGN.md §6): SFT on TRL's SFTTrainer (`training.sft`), configs
(`training.config`), SFT examples (`training.data`), pickle-free trainer checkpoints (`training.state_io`)."""

from tgpo_embodied.training.config import ConfigError, SFTRunConfig, config_from_dict, load_config

__all__ = ["ConfigError", "SFTRunConfig", "config_from_dict", "load_config"]
