# The recipe of the shipped online policy (offroad/assets/policies/ppo_online.zip)
# on the bench/bench_rl.py task: the 40 m world, goals 8-15 m, 300-step episodes.
#
#   offroad train --hparams assets/hparams/ppo_small_online.yaml \
#     --config assets/small_world.yaml --mode online --goal-distance 8 15 \
#     --out out/ppo_online
#
# 60 minutes of wall time on a 2-core machine (time_limit_s), evaluation included.
timesteps: 5000000
time_limit_s: 3600
# 8 envs in 2 worker processes (one per core) of 4 each: an online step (LiDAR and
# mapping) costs enough that both cores stepping envs beats one
n_envs: 8
vec_env: batched
# 10 episodes per training world, each with a new start and goal: most world builds skipped
episodes_per_world: 10
max_episode_steps: 300
n_steps: 256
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
eval_every: 50000
eval_episodes: 10
checkpoint_every: 100000
