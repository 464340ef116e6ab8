command: python -m baselines.sb3.train --scenario intersection --robots 4 --timesteps
  3400000 --max-minutes 14 --select-every 250000 --out baselines/sb3/checkpoints/intersection_4
args:
  scenario: intersection
  robots: 4
  timesteps: 3400000
  out: baselines/sb3/checkpoints/intersection_4
  seed: 0
  init_from: ''
  hyperparams: /work/main/baselines/sb3/hyperparams.yml
  copies: 0
  threads: 1
  max_minutes: 14.0
  eval_episodes: 0
  save_every: 0
  select_every: 250000
  select_seeds: 20
  verbose: 0
algo: ppo
copies: 4
num_envs: 16
hyperparams:
  algo: ppo
  copies: 4
  env:
    max_cycles: 500
    collision_terminates: true
    reward: &id001
      progress: 1.0
      arrival: 5.0
      collision: 40.0
      lateness: 0.1
      effort: 0.01
  features:
    action_mode: velocity
  ppo:
    n_steps: 256
    batch_size: 1024
    n_epochs: 10
    learning_rate: lin_3.0e-4
    gamma: 0.99
    gae_lambda: 0.95
    clip_range: 0.2
    ent_coef: 0.0
    vf_coef: 0.5
    max_grad_norm: 0.5
    policy_kwargs:
      net_arch:
        pi:
        - 64
        - 64
        vf:
        - 64
        - 64
      log_std_init: -0.5
features:
  waypoint_scale: 10.0
  time_scale: 20.0
  peer_scale: 5.0
  clip: 5.0
  rotate_actions: true
  action_mode: velocity
  velocity_tau: 0.1
env:
  scenario: intersection
  num_robots: 4
  max_cycles: 500
  collision_terminates: true
  reward: *id001
versions:
  mrenv: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
timesteps_done: 2890640
wall_time_s: 844.1
selection:
  seeds: 10000..10019
  kept:
    timesteps: 1750000
    success_rate: 0.95
  history:
  - timesteps: 250000
    success_rate: 0.5625
  - timesteps: 500000
    success_rate: 0.825
  - timesteps: 750000
    success_rate: 0.775
  - timesteps: 1000000
    success_rate: 0.9375
  - timesteps: 1250000
    success_rate: 0.9
  - timesteps: 1500000
    success_rate: 0.925
  - timesteps: 1750000
    success_rate: 0.95
  - timesteps: 2000000
    success_rate: 0.9375
  - timesteps: 2250000
    success_rate: 0.9125
  - timesteps: 2500000
    success_rate: 0.925
  - timesteps: 2750000
    success_rate: 0.825
  - timesteps: 2890640
    success_rate: 0.875
note: trained with --out /tmp/runs/i4_F --verbose 1 and copied here (model.zip, config.yml,
  learning_curve.png, monitor.csv.gz); nothing else differs
