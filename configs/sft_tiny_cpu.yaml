# SFT of the tiny tier on CPU (2 cores): the shipped checkpoint checkpoints/tgpo-tiny-sft.
#   tgpo data build --out data --train 20000 --workers 2
#   tgpo train sft --config configs/sft_tiny_cpu.yaml --data data --out runs/sft-tiny
# Sizing, measured on 2 idle cores: a task is ~1,060 tokens (an ~860-token prompt, 85% of it the scene at ~5.1
# tokens per node). `python benchmarks/sft_throughput.py` (same run, medians): one task per row (pack_tokens: 0,
# batch 1, no padding) 4.0 tasks/s; packing the tasks of a house behind one copy of its scene 3.6 / 3.3 / 4.3 /
# 4.3 tasks/s at pack_tokens 1536 / 2048 / 3072 / 4096 (the masked attention pays back what the shared scene
# saves). Inside the trainer 14k tasks x 1 epoch at 3072 took 64 min.
model: tiny
data: data
out: runs/sft-tiny
train_file: train.jsonl
limit: 12000          # first N training tasks (null: all); 12k x 1 epoch fits ~75 min on 2 cores
epochs: 1
max_steps: -1
batch_size: 1          # per-device micro-batch: one packed row, no padding
grad_accumulation: 1   # one packed row (~8 tasks of a house) per optimiser step: more steps per CPU hour
lr: 1.0e-3             # a from-scratch 4.6 M model needs a far larger step than the paper's 5e-6 fine-tune
lr_scheduler: cosine
warmup_ratio: 0.05
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096       # tokens per row (prompt + completion); longer examples are dropped (counted in log.json)
overlong: drop
pack_tokens: 4096      # tasks of one house share its scene prefix in a row of up to this many tokens
seed: 0
logging_steps: 5
save_steps: 50
save_total_limit: 2
eval_split: null       # e.g. test_easy.jsonl for a periodic SR check (greedy decoding is slow on CPU)
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 640
dtype: fp32
cpu_threads: 2         # idle cores: 2 threads are 1.5x faster than 1; on a busy shared box use 1
vocab_size: 6144
tokenizer_tasks: 5000
tiny: {}               # Qwen2 config overrides of models.TINY_CONFIG (none: 256 hidden, 4 layers)
name: tgpo-tiny-sft
