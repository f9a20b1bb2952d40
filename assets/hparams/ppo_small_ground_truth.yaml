# The recipe of the shipped ground_truth policy (offroad/assets/policies/ppo_ground_truth.zip)
# on the bench/bench_rl.py task: the 40 m world, goals 8-15 m, 300-step episodes.
#
#   offroad train --hparams assets/hparams/ppo_small_ground_truth.yaml \
#     --config assets/small_world.yaml --mode ground_truth --goal-distance 8 15 \
#     --out out/ppo_ground_truth
#
# 30 minutes of wall time on a 2-core machine (time_limit_s), evaluation included.
timesteps: 5000000
time_limit_s: 1800
# 16 envs stepped in turn in the training process: one batched policy forward per step
# (16 rather than 8 halves the rollout's per-step overhead: bench/bench_train.py)
n_envs: 16
vec_env: dummy
# 10 episodes per training world, each with a new start and goal: most world builds skipped
episodes_per_world: 10
max_episode_steps: 300
n_steps: 128
batch_size: 512
n_epochs: 4
learning_rate: 0.0003
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.0
vf_coef: 0.5
max_grad_norm: 0.5
features_extractor: compact
curriculum: true
curriculum_start: [3.0, 6.0]
curriculum_fraction: 0.6
eval_every: 100000
eval_episodes: 10
checkpoint_every: 100000
