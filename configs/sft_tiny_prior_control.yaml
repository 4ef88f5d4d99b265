# The control of configs/sft_tiny_prior.yaml: the same stage (tasks, order, cuts, paraphrases, schedule, seed)
# without the language prior, so that what the prior adds is told apart from one more stage of SFT:
#   tgpo train sft --config configs/sft_tiny_prior_control.yaml --data data-tr --out runs/sft-tiny-control
model: checkpoints/tgpo-tiny-sft
language_prior: false
prior_word_dropout: 0.0
data: data-tr
out: runs/sft-tiny-control
train_file: train.jsonl
limit: 3000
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
subsample_share: 0.7
subsample_nodes: [20, 60]
paraphrase_share: 0.6
paraphrase_rate: 0.15
seed: 8
logging_steps: 20
save_steps: 250
save_total_limit: 2
eval_split: null
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 640
dtype: fp32
cpu_threads: 1
tiny: {}
name: tgpo-tiny-control
