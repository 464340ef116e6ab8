"""A plain `env.step` loop with one QPPlanner per robot; writes a GIF with the plans drawn.

    .venv/bin/python examples/planner_gif.py --robots 8 --seed 0 --out out/intersection.gif
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

import mrenv  # noqa: E402
from mrenv.render import write_video  # noqa: E402
from planner import PlannerConfig, make_policies  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="intersection", choices=mrenv.scenario_names())
    ap.add_argument("--robots", type=int, default=8)
    ap.add_argument("--robot", default="asctec_firefly")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default="best", choices=["paper", "best"])
    ap.add_argument("--every", type=int, default=3, help="keep one frame in EVERY")
    ap.add_argument("--out", default="out/intersection.gif")
    args = ap.parse_args()

    env = mrenv.parallel_env(args.scenario, num_robots=args.robots, robot=args.robot,
                             max_cycles=1500, render_mode="rgb_array")
    cfg = PlannerConfig.paper() if args.config == "paper" else PlannerConfig.best()
    policies = make_policies(env, cfg)
    obs, infos = env.reset(seed=args.seed)
    for i, p in enumerate(policies.values()):
        p.reset(args.seed + i)
    frames = [env.render()]
    step = 0
    while env.agents:
        actions = {a: policies[a].act(obs[a]) for a in env.agents}
        env.set_overlays({a: policies[a].overlay() for a in env.agents})
        obs, rewards, terms, truncs, infos = env.step(actions)
        step += 1
        if step % args.every == 0:
            frames.append(env.render())
    arrived = sum(o == "arrived" for o in env.outcome)
    print(f"{args.scenario}, {args.robots} x {args.robot}, seed {args.seed}: {arrived} arrived, "
          f"{int(env.robot_contacts.sum()) // 2} robot-robot and {int(env.static_contacts.sum())} "
          f"robot-static contacts in {env.time:.1f} s")
    print("wrote", write_video(frames, args.out, fps=max(1, 25 // args.every)))


if __name__ == "__main__":
    main()
