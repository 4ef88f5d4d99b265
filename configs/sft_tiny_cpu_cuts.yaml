# Stage 2 of the tiny tier's CPU recipe (the measured checkpoint; see the README, "The learned policy"):
#   stage 1: tgpo train sft --config configs/sft_tiny_cpu.yaml --data data --out runs/sft-tiny-stage1 --stop-after 700
#   stage 2: tgpo train sft --config configs/sft_tiny_cpu_cuts.yaml --data data --out runs/sft-tiny
# Stage 1 (700 steps of full houses, 26 min on 2 cores) learns the format; stage 2 continues from it with 85% of
# the tasks on their house cut to 20-60 nodes (training.augment): a step on a cut house costs ~0.25 s against
# ~2.2 s for a packed row of a full house, and these many cheap steps are where copying (an object's later
# mentions) and then grounding (its first mention) began to be learned. 12,674 steps, ~63 min on 2 cores.
model: runs/sft-tiny-stage1/final
data: data
out: runs/sft-tiny
train_file: train.jsonl
limit: 14000
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1   # one row per step: a cut house's task, or a packed row of a full house's tasks
lr: 1.0e-3
lr_scheduler: cosine
warmup_ratio: 0.03
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096      # the full houses' tasks (15%) still share their scene prefix
subsample_share: 0.85  # tasks on a cut of their house
subsample_nodes: [20, 60]
seed: 0
logging_steps: 20
save_steps: 250
save_total_limit: 2
eval_split: null
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 640
dtype: fp32
cpu_threads: 2
tiny: {}
name: tgpo-tiny-sft
