command: python -m baselines.sb3.train --scenario intersection --robots 8 --timesteps
  2400000 --max-minutes 14.5 --init-from /tmp/runs/i4_E/model.zip --select-every 200000
  --out /tmp/runs/i8_E --verbose 1
args:
  scenario: intersection
  robots: 8
  timesteps: 2400000
  out: /tmp/runs/i8_E
  seed: 0
  init_from: /tmp/runs/i4_E/model.zip
  hyperparams: /work/main/baselines/sb3/hyperparams.yml
  copies: 0
  threads: 1
  max_minutes: 14.5
  eval_episodes: 0
  save_every: 0
  select_every: 200000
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
timesteps_done: 2400256
wall_time_s: 485.1
selection:
  seeds: 10000..10019
  kept: &id002
    timesteps: 2000000
    success_rate: 0.68125
  history:
  - timesteps: 200000
    success_rate: 0.53125
  - timesteps: 400000
    success_rate: 0.55
  - timesteps: 600000
    success_rate: 0.58125
  - timesteps: 800000
    success_rate: 0.5375
  - timesteps: 1000000
    success_rate: 0.6375
  - timesteps: 1200000
    success_rate: 0.61875
  - timesteps: 1400000
    success_rate: 0.6
  - timesteps: 1600000
    success_rate: 0.50625
  - timesteps: 1800000
    success_rate: 0.5375
  - *id002
  - timesteps: 2200000
    success_rate: 0.6625
  - timesteps: 2400000
    success_rate: 0.6375
  - timesteps: 2400256
    success_rate: 0.63125
