# PPO hyperparameters and training env settings, keyed by scenario, then robot count.
# `default` is merged under each robot-count entry (nested dicts merged key by key).
# `env` holds mrenv config keys for the TRAINING env only; evaluation uses the default task.
intersection:
  default:
    algo: ppo
    copies: 4              # env copies; num_envs = copies * robots
    env:
      max_cycles: 500
      collision_terminates: true
      reward: {progress: 1.0, arrival: 5.0, collision: 40.0, lateness: 0.1, effort: 0.01}
    features: {action_mode: velocity}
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
        net_arch: {pi: [64, 64], vf: [64, 64]}
        log_std_init: -0.5
  4:
    copies: 4
  8:
    copies: 2
