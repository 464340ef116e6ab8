"""Parameter-shared SB3 agents: the VecEnv adapter, training script, hyperparameters, checkpoints.

- `vec_env.MultiRobotVecEnv`: one SB3 VecEnv slot per robot (per-robot episodes, truncation,
  seeding, robots that leave early).
- `train`: `python -m baselines.sb3.train --scenario intersection --robots 4 ...`.
- `policy.SB3Policy` / `policy.load_checkpoint('intersection', 4)`: a committed checkpoint as a
  `mrenv` Policy.
"""
