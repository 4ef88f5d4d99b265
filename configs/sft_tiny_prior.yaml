# Route (b) of the language-prior issue: the shipped tiny checkpoint with the frozen MiniLM language prior
# (policy/language_prior.py) added and trained (README, "The learned policy"; docs/learned-policy.md):
#   tgpo data build --out data-tr --seed 0 --train 3000
#   tgpo train sft --config configs/sft_tiny_prior.yaml --data data-tr --out runs/sft-tiny-prior [--resume]
# The projections start at zero, so step 0 is the shipped policy. 70% of the houses are cut to 20-60 nodes
# (cheap steps), 30% stay whole (real houses are whole); 60% of the instructions are paraphrased with
# WordNet synonyms, and 15% of the instructions' words are hidden from the decoder (their vectors kept), so it
# learns to read a word from its vector, as it must for words it never saw.
model: checkpoints/tgpo-tiny-sft
language_prior: true
prior_word_dropout: 0.15
data: data-tr
out: runs/sft-tiny-prior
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
name: tgpo-tiny-prior
