# SFT of the tiny tier on CPU (2 cores): the shipped checkpoint checkpoints/tgpo-tiny-sft.
#   tgpo train sft --config configs/sft_tiny_cpu.yaml --data data --out runs/sft-tiny
# Sizing, measured with this config: on 2 idle cores 1,113 tokens/s with 2 torch threads (719 with 1); on the
# same cores shared with other work (load 4-7) ~400 tokens/s with 1 thread and ~160 with 2 (busy cores stall
# OpenMP: set cpu_threads: 1 there). Examples average ~1,420 tokens (max ~2,600) with the 6k-token vocabulary.
# `limit: 1000` x 1 epoch = 1.4 M tokens: ~21 min on 2 idle cores. All 20k tasks x 1 epoch = 28 M tokens: ~7 h.
model: tiny
data: data
out: runs/sft-tiny
train_file: train.jsonl
limit: 1000            # first N training tasks (null: all)
epochs: 1
max_steps: -1
batch_size: 4          # per-device micro-batch
grad_accumulation: 4   # effective batch 16
lr: 1.0e-3             # a from-scratch 4.6 M model needs a far larger step than the paper's 5e-6 fine-tune
lr_scheduler: cosine
warmup_ratio: 0.05
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096       # tokens (prompt + completion); longer examples are dropped (counted in log.json)
overlong: drop
seed: 0
logging_steps: 5
save_steps: 25
save_total_limit: 2
eval_split: null       # e.g. test_easy.jsonl for a periodic SR check (greedy decoding is slow on CPU)
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 400
dtype: fp32
cpu_threads: 2         # idle cores: 2 threads are 1.5x faster than 1; on a busy shared box use 1
vocab_size: 6144
tokenizer_tasks: 5000
tiny: {}               # Qwen2 config overrides of models.TINY_CONFIG (none: 256 hidden, 4 layers)
name: tgpo-tiny-sft
