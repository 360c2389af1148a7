"""The ``rigid-env`` command line: ``demo``, ``bench env``, ``bench planners``."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rigid_env.cliargs import add_dataclass_options, dataclass_from_options
from rigid_env.config import ScenarioConfig

__all__ = ["main"]


def _demo(ns: argparse.Namespace) -> int:
    import numpy as np

    from baselines import make_policy
    from rigid_env.gym_env import RSSLocalizationEnv
    from rigid_env.render import Renderer

    scenario = dataclass_from_options(ScenarioConfig, ns)
    env = RSSLocalizationEnv(scenario)
    policy = make_policy(ns.policy)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    policy.reset(seed=ns.seed)
    env.reset(seed=ns.seed)
    renderer = Renderer()
    frames: list[np.ndarray] = []
    total = 0.0
    while True:
        if ns.gif and env.sim.epoch[0] % ns.frame_every == 0:
            frame = renderer.draw(env.sim, 0, likelihood=ns.likelihood)
            assert frame is not None
            frames.append(frame)
        _, reward, term, trunc, info = env.step(policy.act(env.state))
        total += float(reward)
        if term or trunc:
            break
    png = out / "episode.png"
    renderer.draw(env.sim, 0, likelihood=ns.likelihood)
    renderer.fig.savefig(png)
    print(f"policy            {ns.policy}")
    print(f"seed              {ns.seed}")
    print(f"epochs            {info['epoch']}")
    print(f"final error       {info['error_m']:.1f} m")
    st = info.get("search_time_s")
    print(f"search time       {'not reached' if st is None else f'{st:.0f} s'}")
    print(f"return            {total:.3f}")
    print(f"wrote             {png}")
    if ns.gif:
        from PIL import Image

        frames.append(np.asarray(renderer.draw(env.sim, 0, likelihood=ns.likelihood)))
        gif = out / "episode.gif"
        imgs = [Image.fromarray(f) for f in frames]
        imgs[0].save(gif, save_all=True, append_images=imgs[1:], duration=100, loop=0)
        print(f"wrote             {gif}")
    return 0


def _bench(ns: argparse.Namespace) -> int:
    out = Path(ns.out)
    res: dict[str, Any]
    if ns.what == "env":
        from rigid_env.bench_env import run_env_bench

        res = run_env_bench(out, steps=ns.steps, accuracy_episodes=ns.accuracy_episodes)
        keys = [
            "gym_raw_steps_per_s",
            "gym_make_steps_per_s",
            "parallel_env_steps_per_s",
            "cartpole_v1_steps_per_s",
            "goal_met",
        ]
    else:
        from rigid_env.bench_planners import run_planner_bench

        res = run_planner_bench(out, quick=ns.quick)
        keys = [k for k in res if k.startswith("goal")]
    for k in keys:
        v = res[k]
        print(f"{k:32s} {v:.1f}" if isinstance(v, float) else f"{k:32s} {v}")
    print(f"wrote {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rigid-env",
        description="UAV-team RSS target localization: environments, planners, benchmarks.",
    )
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="run one episode, print a summary, write a PNG (and GIF)")
    d.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    d.add_argument("--policy", default="rsv", help="policy name from baselines (default: rsv)")
    d.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    d.add_argument("--no-gif", dest="gif", action="store_false", help="skip the GIF")
    d.add_argument("--frame-every", type=int, default=5, help="epochs between GIF frames")
    d.add_argument("--likelihood", action="store_true", help="draw the likelihood surface")
    add_dataclass_options(d, ScenarioConfig, title="scenario")
    d.set_defaults(func=_demo)

    b = sub.add_parser("bench", help="benchmarks that write their figures to files")
    b.add_argument("what", choices=["env", "planners"])
    b.add_argument("--out", default="results/bench", help="output folder (default: results/bench)")
    b.add_argument("--steps", type=int, default=20_000, help="env steps per measurement (env)")
    b.add_argument(
        "--accuracy-episodes", type=int, default=5, help="episodes for the estimator check (env)"
    )
    b.add_argument("--quick", action="store_true", help="a small, fast run (planners)")
    b.set_defaults(func=_bench)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if getattr(ns, "frame_every", 1) < 1:
        parser.error(f"--frame-every must be >= 1, got {ns.frame_every}")
    try:
        return int(ns.func(ns))
    except ValueError as exc:  # bad config values: one clear line, not a traceback
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    raise SystemExit(main())
