# Stage 4 of the tiny tier's CPU recipe, on paraphrased instructions (README, "wording"):
#   tgpo train sft --config configs/sft_tiny_cpu_paraphrase.yaml --data data --out runs/sft-tiny-stage4
# It continues stage 3's weights on the last 4,000 tasks of the 20,000-task build (stage 3 read them),
# shuffled, 60% of them with their instruction paraphrased by WordNet synonym replacement
# (training.paraphrase: EDA's setting, a tenth of the words, every sense), 90% on cut houses as in stage 3.
# 3,932 steps, 39 min on one core. paraphrase_share: 0 gives its control, the same tasks, order and cuts
# without paraphrases (measured: Easy SR 28.4% against 36.2% with them, same run).
model: runs/sft-tiny-stage3/final
data: data
out: runs/sft-tiny-stage4
train_file: train.jsonl
limit: 4000
skip: 16000            # the last 4,000 tasks, in an order drawn with selection_seed
replay: 0
selection_seed: 4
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
seed: 4
logging_steps: 20
save_steps: 500
save_total_limit: 2
eval_split: null
sr_eval_tasks: 10
sr_eval_steps: 0
sr_max_new_tokens: 640
dtype: fp32
cpu_threads: 2        # the measured run used 1, beside its control
tiny: {}
name: tgpo-tiny-sft
