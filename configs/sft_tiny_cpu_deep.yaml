# An experiment on the tiny tier's recipe (README, "The learned policy"): stage 3's model grown to 8 layers.
#   tgpo data build --out data-s1 --seed 1 --train 20000
#   tgpo train sft --config configs/sft_tiny_cpu_deep.yaml --data data-s1 --out runs/sft-tiny-deep
# More SFT of the 4-layer model on the first build's tasks or on a second build's houses
# (`sft_tiny_cpu_fresh.yaml`) left its SR where it was, while it solves 66.5% of Easy tasks it trained on and
# 31.8% of the test split. This stage asks whether depth is what is missing: the same tasks and schedule as
# `sft_tiny_cpu_fresh.yaml`, with each layer followed by a copy whose output projections start at zero
# (`training/depth_expansion.py`), so training starts from stage 3's outputs. 7.1 M parameters (28 MB of fp32 weights;
# within 20 MB only in bf16); each step costs about twice a 4-layer step (about 2 steps/s on 2 cores).
# Measured: at step 4,340 the training loss equals the 4-layer run's at the same steps (within 0.5% in every
# 500-step window). Stopped there, SR not measured: most of the test gap turned out to be the test split's
# unseen wording (benchmarks/wording_gap.py), which no model trained from scratch on our corpus can learn.
model: runs/sft-tiny-stage3/final
expand_layers: 8         # stage 3's 4 layers, each followed by a copy that starts silent
data: data
out: runs/sft-tiny-deep
train_file: train.jsonl
limit: 13000           # the first 13,000 of the fresh build's 20,000 training tasks
epochs: 1
max_steps: -1
batch_size: 1
grad_accumulation: 1   # one row per step: a cut house's task, or a packed row of a full house's tasks
lr: 4.0e-4
lr_scheduler: cosine
warmup_ratio: 0.02
weight_decay: 0.01
max_grad_norm: 1.0
max_length: 4096
overlong: drop
pack_tokens: 4096      # the full houses' tasks (10%) still share their scene prefix
subsample_share: 0.9   # tasks on a cut of their house
subsample_nodes: [20, 60]
seed: 2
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
