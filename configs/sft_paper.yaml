# The paper's SFT setting (tab:sft_hparams): Qwen2.5-7B base, batch 32, 3 epochs, lr 5e-6, warm-up 0.1,
# cutoff 15,000 tokens; bf16 on GPUs. The effective batch is fixed by global_batch, so the same file runs on one
# GPU (accumulation 16) or eight (accumulation 2):
#   accelerate launch -m tgpo_embodied.cli train sft --config configs/sft_paper.yaml --data data --out runs/sft-7b
# A full fine-tune of 7B needs sharding across GPUs (an accelerate config with FSDP or DeepSpeed ZeRO-3).
# Not stated in the paper (assumed, LLaMA-Factory defaults): cosine schedule, weight decay 0, grad clip 1.0.
model: Qwen/Qwen2.5-7B   # hub id (read from the local cache) or a local checkpoint directory
data: data
out: runs/sft-qwen2.5-7b
train_file: train.jsonl
limit: null
epochs: 3
max_steps: -1
batch_size: 2
global_batch: 32
lr: 5.0e-6
lr_scheduler: cosine
warmup_ratio: 0.1
weight_decay: 0.0
max_grad_norm: 1.0
max_length: 15000
overlong: drop
seed: 0
logging_steps: 10
save_steps: 200
save_total_limit: 3
eval_split: test_easy.jsonl
sr_eval_tasks: 50
sr_eval_steps: 500
sr_max_new_tokens: 1024
dtype: bf16
gradient_checkpointing: true
name: tgpo-qwen2.5-7b-sft
