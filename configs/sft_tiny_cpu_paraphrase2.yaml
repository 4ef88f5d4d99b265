# Stage 5 of the tiny tier's CPU recipe (README, "wording"):
#   tgpo train sft --config configs/sft_tiny_cpu_paraphrase2.yaml --data data --out runs/sft-tiny-stage5
# Stage 4 again, from stage 4's weights, on 4,000 tasks drawn from the build's last 8,000 (another
# order and other cuts and paraphrases: seed 5), 60% of them paraphrased. 3,900 steps, 22 min on 2 cores.
model: runs/sft-tiny-stage4/final
data: data
out: runs/sft-tiny-stage5
train_file: train.jsonl
limit: 4000
skip: 12000            # 4,000 of the last 8,000 tasks, drawn with selection_seed
replay: 0
selection_seed: 5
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
seed: 5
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
