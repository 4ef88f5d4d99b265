# Stage 3 of the tiny tier's CPU recipe (see the README, "The learned policy"):
#   stage 3: tgpo train sft --config configs/sft_tiny_cpu_stage3.yaml --data data --out runs/sft-tiny-stage3
# It continues stage 2's weights (runs/sft-tiny/final) at half stage 2's learning rate on 12,000 tasks: the
# 6,000 of a 20,000-task build that stage 2 never saw (it read the first 14,000) and 6,000 of those it did,
# shuffled together, 90% of them on cut houses. 11,480 steps, about an hour on 2 idle cores (the measured
# run: 84 min, sharing them with evaluations), final loss 0.23.
model: runs/sft-tiny/final
data: data
out: runs/sft-tiny-stage3
train_file: train.jsonl
limit: 12000
skip: 14000            # the tasks stage 2 trained on ...
replay: 6000           # ... of which 6,000 come back, shuffled in with the 6,000 it did not see
selection_seed: 3
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1   # one row per step: a cut house's task, or a packed row of a full house's tasks
lr: 5.0e-4
lr_scheduler: cosine
warmup_ratio: 0.02
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096      # the full houses' tasks (15%) still share their scene prefix
subsample_share: 0.9   # tasks on a cut of their house
subsample_nodes: [20, 60]
seed: 1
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
