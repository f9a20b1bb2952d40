# The default PPO recipe of `offroad train` (every key is optional; see
# offroad.envs.hparams.PPOHyperparams for the ranges). Recipes per task sit next to it:
# ppo_small_ground_truth.yaml and ppo_small_online.yaml are those of the shipped policies.
#
#   offroad train --hparams assets/hparams/ppo.yaml --mode ground_truth --out out/ppo
timesteps: 100000
# stop early after this wall time, seconds (leave out: train all the timesteps)
# time_limit_s: 1800
# 16 envs; vec_env auto: all in this process in ground_truth mode (dummy), one worker
# process per core stepping its share of them in the modes with a LiDAR (batched);
# threaded: all in this process, a thread per core; subproc: one process per env
n_envs: 16
vec_env: auto
# glibc's mmap threshold for the training process, MiB (null: glibc's default)
mmap_threshold_mb: 1024
# episodes in a row on one training world, each with a new start and goal
episodes_per_world: 10
# PPO (stable-baselines3 names)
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
# near goals first: the goal range widens from curriculum_start (metres) to the env's
# full range over the first curriculum_fraction of training
curriculum: true
curriculum_start: [5.0, 10.0]
curriculum_fraction: 0.5
# held-out evaluation (world seeds 1000000 on) every eval_every env steps, and at the end
eval_every: 10000
eval_episodes: 10
checkpoint_every: 10000
# the network for the image observations: compact (offroad.envs.policies) or nature
# (SB3's NatureCNN, about 3x the compute)
features_extractor: compact
# threads of torch in the training process (leave out for torch's default)
# torch_threads: 2
