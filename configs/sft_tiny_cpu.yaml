# SFT of the tiny tier on CPU (2 cores), stage 1 of the recipe of the measured checkpoint (README, "The learned
# policy"): full houses, from scratch (tokenizer trained on the first 5,000 tasks).
#   tgpo data build --out data --train 20000 --workers 2
#   tgpo train sft --config configs/sft_tiny_cpu.yaml --data data --out runs/sft-tiny-stage1 --stop-after 700
#   then stage 2: configs/sft_tiny_cpu_cuts.yaml
# The whole schedule is 1,746 steps (12k tasks packed per house into rows of up to 4,096 tokens, ~2.2 s a row);
# --stop-after 700 keeps it and ends at step 700 (26 min), where the format is learned (97% of its tokens right
# under teacher forcing) but copying is not (an object's later mentions 24% right). The first run, with the
# indented scene tree, full houses only (14k tasks, 1,213 steps, 64 min), gave SR 0 on every test split.
# Throughput, `python benchmarks/sft_throughput.py` (same run, medians, before the scene lines named their parent):
# one task per row (pack_tokens: 0, batch 1, no padding) 4.0 tasks/s; packing the tasks of a house behind one copy
# of its scene 3.6 / 3.3 / 4.3 / 4.3 tasks/s at pack_tokens 1536 / 2048 / 3072 / 4096 (the masked attention pays
# back what the shared scene saves).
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
