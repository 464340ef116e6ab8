command: python -m baselines.mappo.train --out baselines/mappo/checkpoints/mixed --max-minutes
  42 --snapshot-every 6 --select 2 --select-on intersection:8,circle_swap:4,doorway:4,obstacle_field:4
args:
  config: baselines/mappo/config.yml
  out: baselines/mappo/checkpoints/mixed
  seed: 0
  max_minutes: 42.0
  frames: 0
  snapshot_every: 6
  select: 2
  select_on: intersection:8,circle_swap:4,doorway:4,obstacle_field:4
  threads: 1
config:
  mix:
  - scenario: intersection
    robots: 2
    weight: 0.5
  - scenario: intersection
    robots: 4
    weight: 1.0
  - scenario: intersection
    robots: 6
    weight: 1.0
  - scenario: intersection
    robots: 8
    weight: 2.0
  - scenario: intersection
    robots: 10
    weight: 1.0
  - scenario: intersection
    robots: 12
    weight: 1.0
  - scenario: circle_swap
    robots: 4
    weight: 0.75
  - scenario: circle_swap
    robots: 6
    weight: 0.5
  - scenario: doorway
    robots: 4
    weight: 0.75
  - scenario: obstacle_field
    robots: 4
    weight: 0.75
  - scenario: obstacle_field
    robots: 8
    weight: 0.5
  max_robots: 12
  env:
    max_cycles: 500
    collision_terminates: true
    reward:
      progress: 1.0
      arrival: 5.0
      collision: 40.0
      lateness: 0.1
      effort: 0.01
  features:
    action_mode: velocity
  init_from: baselines/sb3/checkpoints/intersection_8/actor.npz
  init_std: 0.3
  critic_warmup_iters: 3
  actor_lr: 0.0001
  critic_lr: 0.0005
  actor:
    num_cells:
    - 64
    - 64
    activation: Tanh
  critic:
    num_cells:
    - 128
    - 128
    activation: Tanh
  algorithm:
    share_param_critic: false
    clip_epsilon: 0.2
    entropy_coef: 0.0
    critic_coef: 1.0
    loss_critic_type: l2
    lmbda: 0.95
    scale_mapping: biased_softplus_1.0
    use_tanh_normal: false
    minibatch_advantage: false
  experiment:
    gamma: 0.99
    lr: 5.0e-05
    adam_eps: 1.0e-06
    clip_grad_norm: true
    clip_grad_val: 5.0
    adam_extra_kwargs:
      foreach: true
    on_policy_collected_frames_per_batch: 4000
    on_policy_n_envs_per_worker: 8
    on_policy_n_minibatch_iters: 10
    on_policy_minibatch_size: 800
    max_n_frames: 3000000
stopped_by: wall clock
frames: 268000
iterations: 66
wall_time_s: 2539.3
versions:
  mrenv: 0.1.0
  benchmarl: 1.5.2
  torchrl: 0.11.1
  torch: 2.13.0+cpu
selection:
  seeds: 10000..10001
  kept: &id001
    actor: actor_0042.npz
    mean: 0.28125
    intersection_8: 0.75
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  history:
  - actor: actor_0006.npz
    mean: 0.25
    intersection_8: 0.5
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.5
  - actor: actor_0012.npz
    mean: 0.203125
    intersection_8: 0.4375
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  - actor: actor_0018.npz
    mean: 0.25
    intersection_8: 0.625
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  - actor: actor_0024.npz
    mean: 0.234375
    intersection_8: 0.5625
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  - actor: actor_0030.npz
    mean: 0.203125
    intersection_8: 0.5625
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.25
  - actor: actor_0036.npz
    mean: 0.203125
    intersection_8: 0.5625
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.25
  - *id001
  - actor: actor_0048.npz
    mean: 0.203125
    intersection_8: 0.5625
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.25
  - actor: actor_0054.npz
    mean: 0.25
    intersection_8: 0.75
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.25
  - actor: actor_0060.npz
    mean: 0.265625
    intersection_8: 0.6875
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  - actor: actor_0066.npz
    mean: 0.265625
    intersection_8: 0.6875
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
  - actor: actor.npz
    mean: 0.265625
    intersection_8: 0.6875
    circle_swap_4: 0.0
    doorway_4: 0.0
    obstacle_field_4: 0.375
