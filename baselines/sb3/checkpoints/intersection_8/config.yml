command: python -m baselines.sb3.train --scenario intersection --robots 8 --timesteps
  3200000 --max-minutes 14 --select-every 250000 --init-from baselines/sb3/checkpoints/intersection_4/model.zip
  --out baselines/sb3/checkpoints/intersection_8 --verbose 1
args:
  scenario: intersection
  robots: 8
  timesteps: 3200000
  out: baselines/sb3/checkpoints/intersection_8
  seed: 0
  init_from: baselines/sb3/checkpoints/intersection_4/model.zip
  hyperparams: /work/main/baselines/sb3/hyperparams.yml
  copies: 0
  threads: 1
  max_minutes: 14.0
  eval_episodes: 0
  save_every: 0
  select_every: 250000
  select_seeds: 20
  verbose: 1
algo: ppo
copies: 2
num_envs: 16
hyperparams:
  algo: ppo
  copies: 2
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
  num_robots: 8
  max_cycles: 500
  collision_terminates: true
  reward: *id001
versions:
  mrenv: 0.1.0
  stable_baselines3: 2.9.2
  torch: 2.13.0+cpu
timesteps_done: 3203072
wall_time_s: 789.0
selection:
  seeds: 10000..10019
  kept:
    timesteps: 2000000
    success_rate: 0.8375
  history:
  - timesteps: 250000
    success_rate: 0.78125
  - timesteps: 500000
    success_rate: 0.79375
  - timesteps: 750000
    success_rate: 0.8
  - timesteps: 1000000
    success_rate: 0.74375
  - timesteps: 1250000
    success_rate: 0.7625
  - timesteps: 1500000
    success_rate: 0.81875
  - timesteps: 1750000
    success_rate: 0.74375
  - timesteps: 2000000
    success_rate: 0.8375
  - timesteps: 2250000
    success_rate: 0.75
  - timesteps: 2500000
    success_rate: 0.825
  - timesteps: 2750000
    success_rate: 0.7625
  - timesteps: 3000000
    success_rate: 0.79375
  - timesteps: 3203072
    success_rate: 0.8125
note: monitor.csv was gzipped to monitor.csv.gz after training; nothing else differs
