# An experiment on stage 7's tasks (README, "The learned policy"): the prompt also lists the scene nodes the
# instruction names by their type's words (`prompt_mentions`, tgpo_embodied/policy/mentions.py):
#   tgpo train sft --config configs/sft_tiny_cpu_mentions.yaml --data data --out runs/sft-tiny-mentions
# Everything else is sft_tiny_cpu_paraphrase4.yaml (stage 7: from the shipped checkpoint, 4,000 tasks of the
# build's last 16,000 drawn with seed 7, 60% paraphrased), so stage 7 is its control.
# 3,925 steps, 23 min on 2 cores. It did not help (repeated subgoals dropped, greedy, test splits): Easy 41.8,
# Complex 24.1, Abstract 17.6% against stage 7's 40.6 / 23.9 / 18.4% and the shipped 44.4 / 23.2 / 20.3%; with
# the line after the instruction (commit 2e65c1e) 39.7 / 27.7 / 16.7%. Not shipped.
model: checkpoints/tgpo-tiny-sft
data: data
out: runs/sft-tiny-mentions
train_file: train.jsonl
limit: 4000
skip: 4000             # 4,000 of the last 16,000 tasks, drawn with selection_seed
replay: 0
selection_seed: 7
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1
lr: 3.0e-4
lr_scheduler: cosine
warmup_ratio: 0.02
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096
subsample_share: 0.9
subsample_nodes: [20, 60]
paraphrase_share: 0.6
paraphrase_rate: 0.1
prompt_mentions: true
seed: 7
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
