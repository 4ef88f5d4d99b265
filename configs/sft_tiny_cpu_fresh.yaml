# An experiment on the tiny tier's recipe (README, "The learned policy"), not part of the shipped checkpoint's:
# stage 3's model on fresh houses.
#   tgpo data build --out data-s1 --seed 1 --train 20000
#   tgpo train sft --config configs/sft_tiny_cpu_fresh.yaml --data data-s1 --out runs/sft-tiny-fresh
# Stage 3's model solves 66.5% of 100 Easy tasks it trained on but 31.8% of the test split, so it may have
# learned the seed-0 build's 1,000 training houses rather than houses in general. This stage continues it on
# a second build (seed 1: 1,000 other houses, no closer to the test houses than the first build's are), 13,000
# of its 20,000 training tasks, 90% of them on cut houses, at a little under stage 3's learning rate.
# Measured: 12,343 steps, 72 min on 2 cores, final loss 0.24; SR 29.2 / 13.8 / 15.1% (Easy / Complex /
# Abstract), feasible 93.8 / 50.0 / 88.9%, against stage 3's 31.8 / 15.3 / 18.8%: new houses do not lift it
# (one more stage on the first build's tasks did not either: 29.8% Easy, 18.2% Abstract). Most of the test gap
# is the test split's unseen wording instead (benchmarks/wording_gap.py, README).
model: runs/sft-tiny-stage3/final
data: data
out: runs/sft-tiny-fresh
train_file: train.jsonl
limit: 13000           # the first 13,000 of the fresh build's 20,000 training tasks
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1   # one row per step: a cut house's task, or a packed row of a full house's tasks
lr: 4.0e-4
lr_scheduler: cosine
warmup_ratio: 0.02
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096      # the full houses' tasks (10%) still share their scene prefix
subsample_share: 0.9   # tasks on a cut of their house
subsample_nodes: [20, 60]
seed: 2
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
