command: python -m baselines.sb3.train --scenario intersection --robots 4 --timesteps
  2600000 --max-minutes 14.5 --out /tmp/runs/i4_E --hyperparams /tmp/runs/hpE.yml
  --save-every 500000 --verbose 1
args:
  scenario: intersection
  robots: 4
  timesteps: 2600000
  out: /tmp/runs/i4_E
  seed: 0
  init_from: ''
  hyperparams: /tmp/runs/hpE.yml
  copies: 0
  threads: 1
  max_minutes: 14.5
  eval_episodes: 0
  save_every: 500000
  verbose: 1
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
timesteps_done: 2600960
wall_time_s: 640.6
