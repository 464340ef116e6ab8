"""Adapters to the multi-agent RL libraries (the `marl` extra).

Each submodule imports its library only when it is itself imported, so `import mrenv` never
needs torch, TorchRL, BenchMARL or Ray:

- `mrenv.integrations.torchrl`: a TorchRL env with the agent mask and per-robot done.
- `mrenv.integrations.benchmarl`: a BenchMARL task per scenario.
- `mrenv.integrations.rllib`: an RLlib `MultiAgentEnv` and `register()`.
"""
