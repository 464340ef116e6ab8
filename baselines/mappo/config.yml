# MAPPO (BenchMARL) on a mix of scenarios and team sizes: `python -m baselines.mappo.train`.
# Every key is read by baselines/mappo/train.py; the resolved copy is saved beside the checkpoint.
mix:                 # (scenario, robots, weight): one entry is drawn per episode
  - {scenario: intersection, robots: 2, weight: 0.5}
  - {scenario: intersection, robots: 4, weight: 1.0}
  - {scenario: intersection, robots: 6, weight: 1.0}
  - {scenario: intersection, robots: 8, weight: 2.0}
  - {scenario: intersection, robots: 10, weight: 1.0}
  - {scenario: intersection, robots: 12, weight: 1.0}
  - {scenario: circle_swap, robots: 4, weight: 0.75}
  - {scenario: circle_swap, robots: 6, weight: 0.5}
  - {scenario: doorway, robots: 4, weight: 0.75}
  - {scenario: obstacle_field, robots: 4, weight: 0.75}
  - {scenario: obstacle_field, robots: 8, weight: 0.5}
max_robots: 12       # agent slots; smaller teams leave the last slots absent (masked)
env:                 # mrenv keys of the TRAINING envs (evaluation uses the default task)
  max_cycles: 500
  collision_terminates: true
  reward: {progress: 1.0, arrival: 5.0, collision: 40.0, lateness: 0.1, effort: 0.01}
features: {action_mode: velocity}   # baselines.features.EgoFeatures settings (as the SB3 PPO)
init_from: baselines/sb3/checkpoints/intersection_8/actor.npz  # actor warm start ('' for none)
init_std: 0.3        # initial action std of the warm-started actor
critic_warmup_iters: 3   # iterations that train the critic only (actor lr 0)
actor_lr: 1.0e-4     # Adam learning rates (BenchMARL has one `lr`; these override it)
critic_lr: 5.0e-4
actor: {num_cells: [64, 64], activation: Tanh}
critic: {num_cells: [128, 128], activation: Tanh}   # one per agent slot, on the state
algorithm:           # benchmarl MappoConfig
  share_param_critic: false   # per-slot values from the centralised state
  clip_epsilon: 0.2
  entropy_coef: 0.0
  critic_coef: 1.0
  loss_critic_type: l2
  lmbda: 0.95
  scale_mapping: biased_softplus_1.0
  use_tanh_normal: false      # Gaussian mean, clipped by the env (as the SB3 PPO); exported as is
  minibatch_advantage: false
experiment:          # benchmarl ExperimentConfig overrides
  gamma: 0.99
  lr: 5.0e-5
  adam_eps: 1.0e-6
  clip_grad_norm: true
  clip_grad_val: 5.0
  adam_extra_kwargs: {foreach: true}
  on_policy_collected_frames_per_batch: 4000
  on_policy_n_envs_per_worker: 8
  on_policy_n_minibatch_iters: 10
  on_policy_minibatch_size: 800
  max_n_frames: 3000000
