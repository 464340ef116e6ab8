"""MAPPO baseline (BenchMARL) with a centralised critic, trained on a mix of scenarios and team
sizes; `baselines.mappo.policy` runs the committed actor in numpy (policy `mappo`)."""
