# Stage 7 of the tiny tier's CPU recipe, an experiment that did not help (README, "wording"):
#   tgpo train sft --config configs/sft_tiny_cpu_paraphrase4.yaml --data data --out runs/sft-tiny-stage7
# Stage 6 again, from the shipped checkpoint (stage 6), on 4,000 tasks drawn from the build's last 16,000
# (seed 7), 60% of them paraphrased. 3,925 steps, 33 min on one core beside a second run, the same with
# paraphrase_rate 0.25. Neither beat stage 6 beyond noise (repeated subgoals dropped, greedy, test splits): Easy 40.6
# and 44.2% against 44.4%, Abstract 18.4 and 18.5% against 20.3%, Complex 23.9 and 24.8% against 23.2%.
model: checkpoints/tgpo-tiny-sft
data: data
out: runs/sft-tiny-stage7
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
