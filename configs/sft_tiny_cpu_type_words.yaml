# An experiment on the tiny tier's recipe (README, "The learned policy"), not part of the shipped checkpoint's:
# stage 3's weights and vocabulary under the `type-words` pre-tokenisation, where an object's type is its words
# (`closet` `_` `organizer` `_61`, the instruction's own tokens) instead of one token (`closet_organizer`).
#   tgpo train sft --config configs/sft_tiny_cpu_type_words.yaml --data data --out runs/sft-tiny-type-words
# The tasks: 10,000 drawn from the whole 20k training file (the second half's, plus half as many of the first
# half's, shuffled), 90% of them on cut houses; stage 3's learning rate with a longer warm-up.
# Measured: 9,626 steps, 55 min on 2 cores, final loss 0.24; SR 17.8 / 9.6 / 12.1% (Easy / Complex /
# Abstract), feasible 73.3 / 45.7 / 68.5%, against stage 3's 31.8 / 14.7 / 18.8%: an hour does not re-learn
# what the three stages learned about the old tokens.
model: runs/sft-tiny-stage3/final
pretokenization: type-words
data: data
out: runs/sft-tiny-type-words
train_file: train.jsonl
skip: 10000
replay: 5000
selection_seed: 5
limit: 10000
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1   # one row per step: a cut house's task, or a packed row of a full house's tasks
lr: 5.0e-4
lr_scheduler: cosine
warmup_ratio: 0.03
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096      # the full houses' tasks (10%) still share their scene prefix
subsample_share: 0.9   # tasks on a cut of their house
subsample_nodes: [20, 60]
seed: 3
logging_steps: 20
save_steps: 500
save_total_limit: 2
eval_split: null
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 640
dtype: fp32
cpu_threads: 2
tiny: {}
name: tgpo-tiny-sft
