"""The ``rigid-env`` command line: ``demo``, ``bench env``, ``bench planners``, ``evaluate``,
``train``, ``suite``, ``select``.

Exit codes (:data:`EXIT_CODES`, also in ``rigid-env --help``): 0 success, 1 an evaluation
episode failed, 2 bad input (options, a config value, a folder that is taken, locked or holds
nothing to resume), 3 an I/O error or a missing file (read-only or full disk, missing model),
130 interrupted (Ctrl-C; ``--resume`` continues).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rigid_env.cliargs import (
    _parser_for,
    add_dataclass_options,
    dataclass_from_options,
    given_options,
)
from rigid_env.core.config import (
    REWARD_KINDS,
    EstimatorConfig,
    RewardConfig,
    ScenarioConfig,
    estimator_for,
)
from rigid_env.core.info import search_time
from rigid_env.envs.scenarios import SCENARIOS

__all__ = ["EXIT_CODES", "main"]

EXIT_OK, EXIT_EPISODE_FAILED, EXIT_USAGE, EXIT_IO, EXIT_INTERRUPTED = 0, 1, 2, 3, 130
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "success",
    EXIT_EPISODE_FAILED: "evaluate, suite or select: some episode failed (its seed in the message)",
    EXIT_USAGE: "bad input: an option or config value, a taken or locked --out, nothing to resume",
    EXIT_IO: "I/O error or missing file: read-only or full disk, a missing model or folder",
    EXIT_INTERRUPTED: "interrupted (Ctrl-C); --resume continues",
}

_SECURITY_NOTE = """\
security: a PPO model (ppo:<model.zip>) is a stable-baselines3 archive, whose format holds
  pickled Python objects that can run code when loaded. rigid-env loads models without
  unpickling them (every pickled entry is rebuilt from the run's config.json), but evaluate
  only models and run folders from people you trust.
"""


def _demo(ns: argparse.Namespace) -> int:
    import numpy as np

    from rigid_env.baselines import make_policy
    from rigid_env.envs.gym_env import RSSLocalizationEnv
    from rigid_env.envs.render import Renderer

    if ns.seed < 0:  # numpy's own message ("expected non-negative integer") names no option
        raise ValueError(f"--seed must be an integer >= 0, got {ns.seed}")
    scenario = scenario_from_options(ns)
    env = RSSLocalizationEnv(scenario, estimator=_estimator_from_options(ns, scenario))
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
    st = search_time(info)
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


def _suite(ns: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from rigid_env.evaluation.suite import (
        REFERENCE_POLICIES,
        SuiteConfig,
        leaderboard_tables,
        resume_config,
        run_suite,
    )

    given: dict[str, Any] = {
        "scenarios": tuple(ns.scenario) if ns.scenario else None,
        "policies": REFERENCE_POLICIES + tuple(ns.policy) if ns.policy else None,
        "models": ns.models,
        "selection": ns.selection,
        "episodes": ns.episodes,
        "base_seed": ns.seed,
    }
    given = {k: v for k, v in given.items() if v is not None}
    # resume: the stored options; a given one that differs is refused
    config = resume_config(ns.out, **given) if ns.resume else SuiteConfig(**given)
    command = ["rigid-env", *(argv if argv is not None else sys.argv[1:])]
    board = run_suite(
        config,
        ns.out,
        workers=ns.workers,
        backend=ns.backend,
        ray_address=ns.ray_address,
        resume=ns.resume,
        force=ns.force,
        progress=not ns.no_progress,
        command=command,
    )
    print(leaderboard_tables(board))
    print(f"wrote {ns.out}")
    failed = board.get("failed_episodes") or []
    if failed:
        print(
            f"rigid-env: {len(failed)} episode(s) failed: "
            + ", ".join(f"{f['scenario']} {f['policy']} seed {f['seed']}" for f in failed[:20])
            + (" ..." if len(failed) > 20 else "")
            + f" (tracebacks in {ns.out}/<scenario>/evaluate.log; those policies' numbers use "
            "their complete episodes; once the cause is fixed, rerun with --resume)",
            file=sys.stderr,
        )
        return EXIT_EPISODE_FAILED
    return EXIT_OK


def _add_backend(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--ray-address`` of the commands that run episodes in parallel."""
    p.add_argument(
        "--backend",
        choices=["process", "ray"],
        default="process",
        help="local processes, or Ray tasks (needs ray; default: process)",
    )
    p.add_argument(
        "--ray-address", help="Ray cluster address (default: $RAY_ADDRESS, else a local Ray)"
    )


def _select(ns: argparse.Namespace, argv: Sequence[str] | None) -> int:
    from rigid_env.evaluation.selection import (
        SelectionConfig,
        resume_selection_config,
        run_selection,
    )

    given: dict[str, Any] = {
        "models": ns.models,
        "scenarios": tuple(ns.scenario) if ns.scenario else None,
        "episodes": ns.episodes,
        "handoff": tuple(ns.handoff) if ns.handoff else None,
    }
    given = {k: v for k, v in given.items() if v is not None}
    if ns.resume:  # the stored options; a given one that differs is refused
        config = resume_selection_config(ns.out, **given)
    elif ns.models is None:
        raise ValueError("--models is required: the folder of trained runs <scenario>/<run>/")
    else:
        config = SelectionConfig(**given)
    command = ["rigid-env", *(argv if argv is not None else sys.argv[1:])]
    docs = run_selection(
        config,
        ns.out,
        workers=ns.workers,
        backend=ns.backend,
        ray_address=ns.ray_address,
        resume=ns.resume,
        force=ns.force,
        progress=not ns.no_progress,
        command=command,
    )
    failed = []
    for sid, doc in docs.items():
        h = doc["horizon_s"]

        def t80(v: float | None, h: float = h) -> str:
            return "-" if v is None else f"> {h:g}" if v > h else f"{v:.0f}"

        print(
            f"{sid}: picked {doc['picked']} ({doc['episodes']} validation episodes, base seed "
            f"{doc['base_seed']})"
        )
        for label, run in doc["runs"].items():
            print(f"  {label:44s} T80 {t80(run['t80_s']):>6s} s")
            failed += [(sid, label, sd) for sd in run["failed_seeds"]]
        for name, m in doc["methods"].items():
            std = "" if m["std_t80_s"] is None else f" ± {m['std_t80_s']:.1f}"
            print(f"  method {name}: {len(m['runs'])} seeds, T80 {m['mean_t80_s']:.1f}{std} s")
    print(f"wrote {ns.out}")
    if failed:
        print(
            f"rigid-env: {len(failed)} episode(s) failed: "
            + ", ".join(f"{s} {p} seed {sd}" for s, p, sd in failed[:20])
            + (" ..." if len(failed) > 20 else "")
            + f" (tracebacks in {ns.out}/<scenario>/evaluate.log; those runs' numbers use their "
            "complete episodes; once the cause is fixed, rerun with --resume)",
            file=sys.stderr,
        )
        return EXIT_EPISODE_FAILED
    return EXIT_OK


def _warmup(ns: argparse.Namespace) -> int:
    from rigid_env.warmup import warm_up

    print(f"kernels compiled or loaded in {warm_up():.1f} s")
    return 0


def _bench(ns: argparse.Namespace, argv: Sequence[str] | None = None) -> int:
    import dataclasses

    out = Path(ns.out)
    res: dict[str, Any]
    # the scenario only when asked for: each benchmark's own default otherwise (the paper's;
    # the team entries of bench train: rigid_env/RSSSearchTeam-v0)
    asked = hasattr(ns, "scenario") or any(
        hasattr(ns, f.name) for f in dataclasses.fields(ScenarioConfig)
    )
    if ns.what == "compare":
        return _bench_compare(ns, out, asked, argv)
    scenario = scenario_from_options(ns) if asked else None
    # the scenario's own estimator where it sets one (the unknown power); else the benchmark's
    estimator = None
    if scenario is not None and scenario_estimator_fields(ns):
        estimator = _estimator_from_options(ns, scenario)
    if estimator is not None and ns.what in ("planners", "train"):
        raise ValueError(
            f"bench {ns.what} times the estimator's default model; --scenario {ns.scenario} "
            f"sets the estimator's {sorted(scenario_estimator_fields(ns))} (bench env and bench "
            "vector take it)"
        )
    if ns.what == "env":
        from rigid_env.bench.env import run_env_bench

        steps = {} if ns.steps is None else {"steps": ns.steps}
        res = run_env_bench(
            out,
            accuracy_episodes=ns.accuracy_episodes,
            startup=ns.startup,
            scenario=scenario,
            estimator=estimator,
            **steps,
        )
        keys = [
            "gym_raw_steps_per_s",
            "gym_make_steps_per_s",
            "parallel_env_steps_per_s",
            "cartpole_v1_steps_per_s",
            "goal_met",
            "goal",
        ] + (["startup"] if "startup" in res else [])
    elif ns.what == "train":
        from rigid_env.agents.bench_train import run_train_bench

        steps = {} if ns.steps is None else {"timesteps": ns.steps, "team_timesteps": ns.steps}
        res = run_train_bench(out, scenario=scenario, **steps)
        keys = [k for k in res if k.startswith("goal")]
    elif ns.what == "vector":
        from rigid_env.bench.vector import run_vector_bench

        res = run_vector_bench(out, scenario=scenario, estimator=estimator)
        keys = ["goal"] if "goal" in res else []
    else:
        from rigid_env.bench.planners import run_planner_bench

        res = run_planner_bench(out, quick=ns.quick, scenario=scenario)
        keys = [k for k in res if k.startswith("goal")]
    for k in keys:
        v = res[k]
        print(f"{k:32s} {v:.1f}" if isinstance(v, float) else f"{k:32s} {v}")
    print(f"wrote {out}")
    return 0


def _bench_compare(
    ns: argparse.Namespace, out: Path, scenario_asked: bool, argv: Sequence[str] | None
) -> int:
    from rigid_env.bench.compare import MEASURES, run_compare_bench

    if ns.base is None:
        raise ValueError("bench compare needs --base REV, the git revision to time against")
    if scenario_asked:
        raise ValueError("bench compare times the paper scenario; it takes no scenario options")
    steps = {} if ns.steps is None else {"steps": ns.steps}
    res = run_compare_bench(
        out,
        base=ns.base,
        rounds=ns.rounds,
        num_envs=ns.compare_num_envs,
        command=["rigid-env", *(argv if argv is not None else sys.argv[1:])],
        **steps,
    )
    for m in MEASURES:
        r = res["ratio_new_to_old"][m]
        print(f"{m:20s} new/old median {r['median']:.3f} (min {r['min']:.3f}, max {r['max']:.3f})")
    print(f"goal (every median >= {res['goal']['at_least']:.2f}): {res['goal']['met']}")
    print(f"wrote {out / 'compare.json'}")
    return 0


def _planner_help(indent: str = "    ") -> str:
    """The planners of the one registry (rigid_env.baselines.PLANNERS), a line each, for the
    help."""
    import textwrap

    from rigid_env.baselines import PLANNERS  # the planners import the core: imported when needed

    width = max(len(n) for n in PLANNERS)
    lines = []
    for p in PLANNERS.values():
        lines += textwrap.wrap(
            p.help,
            width=94,
            initial_indent=f"{indent}{p.name:<{width}}  ",
            subsequent_indent=indent + " " * (width + 2),
        )
    return "\n".join(lines) + "\n"


_EVALUATE_EPILOG = (
    """\
policies (--policy, repeatable): [LABEL=]NAME[:KEY=VALUE,...]
  NAME      a planner (below) or the dotted path of a factory
            (package.module.callable) returning a policy
  KEY=VALUE a planner option (JSON value, 'none', or a string), e.g. rsv:prune_k=40
  LABEL     the name in tables and figures (default: the spec itself)
  examples  --policy fim --policy full_svd=full_svd:solver=exact
            --policy K5=rsv:prune_k=5 --policy K10=rsv:prune_k=10   (a sweep of K)
  default   the paper's five: fim, full_svd (Monte Carlo with solver=exact), r, rs, rsv
  Timing episodes (--timing-episodes) always use the preset's literal solver (any solver=
  option dropped); only they feed figures/decision_time.png.

planners (rigid_env.baselines.PLANNERS):
{planners}

outputs (in --out): config.json, records.csv.gz (per episode and epoch), timing.csv.gz,
  episodes.csv, summary.json, summary.md, figures/*.png, evaluate.log (failures)
exit status: 0 all episodes ran, 1 some episode failed (seed in the message), 2 bad options
  or a taken, locked or empty (--resume) --out, 3 I/O error or missing file (e.g. a model),
  130 interrupted
one run per --out at a time: a second one is refused while the first holds out/.evaluate.lock
"""
    + _SECURITY_NOTE
)


def add_scenario_options(parser: argparse.ArgumentParser) -> None:
    """``--scenario ID`` and one option per :class:`ScenarioConfig` field (which override the
    scenario's values); :func:`scenario_from_options` resolves them."""
    group = parser.add_argument_group("scenario")
    group.add_argument(
        "--scenario",
        metavar="ID",
        default=argparse.SUPPRESS,
        help="a registered scenario (rigid_env.SCENARIOS: "
        + ", ".join(sorted(SCENARIOS))
        + "); the scenario options below override its fields (default: the paper's scenario, "
        "ScenarioConfig())",
    )
    add_dataclass_options(parser, ScenarioConfig, title="scenario fields")


def scenario_from_options(ns: argparse.Namespace) -> ScenarioConfig:
    """The scenario of the options of :func:`add_scenario_options`: ``--scenario``'s config
    (or the default one), each ScenarioConfig option given replacing that field.

    An unknown id is a ``ValueError`` listing the registered ones (``main``: one line, exit 2).
    """
    import dataclasses

    base = ScenarioConfig()
    if hasattr(ns, "scenario"):
        if ns.scenario not in SCENARIOS:
            raise ValueError(
                f"unknown --scenario {ns.scenario!r}; registered: {', '.join(sorted(SCENARIOS))}"
            )
        base = SCENARIOS[ns.scenario].config()
    given = given_options(ScenarioConfig, ns)
    return dataclasses.replace(base, **given) if given else base


def scenario_estimator_fields(ns: argparse.Namespace) -> dict[str, Any]:
    """The EstimatorConfig fields that ``--scenario``'s scenario sets (its
    :attr:`~rigid_env.envs.scenarios.Scenario.estimator`, e.g. the transmit power unknown);
    none without ``--scenario``. Call after :func:`scenario_from_options` (which refuses an
    unknown id)."""
    return dict(SCENARIOS[ns.scenario].estimator) if hasattr(ns, "scenario") else {}


def _estimator_from_options(ns: argparse.Namespace, scenario: ScenarioConfig) -> EstimatorConfig:
    """The estimator of ``scenario``: ``--scenario``'s estimator fields, each ``--estimator-*``
    option given replacing its field, the region (if not given) the scenario's own
    (:func:`~rigid_env.core.config.estimator_for`)."""
    fields = scenario_estimator_fields(ns)
    fields.update(given_options(EstimatorConfig, ns, prefix="estimator_"))
    return estimator_for(scenario, fields)


def _resumed_experiment(ns: argparse.Namespace, out: Path, given: dict[str, Any]) -> Any:
    """``evaluate --resume`` with options: the stored experiment with the given ones on top.

    Stored dotted-path factories are rebuilt only when ``--policy`` names them again.
    """
    import dataclasses

    from rigid_env.evaluation.orchestrate import refuse_stored_factories
    from rigid_env.evaluation.store import stored_run

    stored = stored_run(out)[0]
    if "policies" not in given:
        refuse_stored_factories(stored, out)
    assert stored.estimator is not None
    return dataclasses.replace(
        stored,
        scenario=scenario_from_options(ns)  # --scenario given: its config, not the stored one
        if hasattr(ns, "scenario")
        else dataclasses.replace(stored.scenario, **given_options(ScenarioConfig, ns)),
        estimator=dataclasses.replace(
            stored.estimator,
            **{
                **scenario_estimator_fields(ns),
                **given_options(EstimatorConfig, ns, prefix="estimator_"),
            },
        ),
        **given,
    )


def _evaluate(ns: argparse.Namespace, argv: Sequence[str] | None) -> int:
    import dataclasses
    import datetime

    from rigid_env.evaluation import EvaluationConfig, PolicySpec, run_evaluation

    scenario_given = hasattr(ns, "scenario") or any(
        hasattr(ns, f.name) for f in dataclasses.fields(ScenarioConfig)
    )
    estimator_given = any(
        hasattr(ns, "estimator_" + f.name) for f in dataclasses.fields(EstimatorConfig)
    )
    experiment_opts = {
        "policies": ns.policy,
        "episodes": ns.episodes,
        "base_seed": ns.seed,
        "timing_episodes": ns.timing_episodes,
        "timing_horizon_epochs": ns.timing_horizon_epochs,
        "report_times_s": ns.report_times,
        "bootstrap_samples": ns.bootstrap_samples,
    }
    given = {k: v for k, v in experiment_opts.items() if v is not None}
    if given.get("timing_horizon_epochs") == 0:
        given["timing_horizon_epochs"] = None  # 0: the scenario's horizon
    if "policies" in given:
        given["policies"] = tuple(PolicySpec.parse(p) for p in given["policies"])
    if "report_times_s" in given:
        given["report_times_s"] = tuple(given["report_times_s"])
    out = ns.out
    if out is None:
        stamp = datetime.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = f"out/evaluate-{stamp}"
    config: EvaluationConfig | None = None
    if ns.resume:
        if given or scenario_given or estimator_given:
            # the stored options, with the ones given on top: run_evaluation refuses the
            # resume (naming the options) if any of them changes the stored experiment
            config = _resumed_experiment(ns, Path(out), given)
    else:
        scenario = scenario_from_options(ns)
        config = EvaluationConfig(
            scenario=scenario,
            estimator=_estimator_from_options(ns, scenario),
            **given,
        )
    command = ["rigid-env", *(argv if argv is not None else sys.argv[1:])]
    res = run_evaluation(
        config,
        out,
        workers=ns.workers,
        backend=ns.backend,
        ray_address=ns.ray_address,
        resume=ns.resume,
        force=ns.force,
        progress=not ns.no_progress,
        command=command,
    )
    print(res.table)
    print(f"wrote {res.out}")
    if res.failures:
        print(
            f"rigid-env: {len(res.failures)} episode(s) failed: "
            + ", ".join(f"{f.policy} episode {f.episode} seed {f.seed}" for f in res.failures)
            + f" (tracebacks in {res.out / 'evaluate.log'}; once the cause is fixed, "
            "rerun with --resume to run only them)",
            file=sys.stderr,
        )
        return EXIT_EPISODE_FAILED
    return EXIT_OK


_TRAIN_EPILOG = (
    """\
modes: central  one policy steers every UAV (Gymnasium env, MultiDiscrete([41] * I))
       shared   one policy shared by every UAV, each on its own observation (--agent-id
                onehot|index adds its identity); --num-envs N episodes x I UAVs are SB3 slots
                of one batched simulation call per step (--vec pettingzoo: N copies of the
                PettingZoo env); --timesteps counts env steps (SB3 gets timesteps x I)
rewards (--reward, or --reward-kind): rigidity (sigma_k shaping), sparse, fim (log det J
  shaping), error (the estimate's error against the true target: a privileged potential);
  weights --reward-w-shaping, --reward-w-success, --reward-w-time; --reward-gamma is also
  PPO's discount; --reward-w-accuracy W [--reward-accuracy-scale-m S] adds
  -W log(1 + error / S) every epoch (privileged; default off)
outputs (in --out): config.json, tb/ (TensorBoard: tensorboard --logdir <out>/tb),
  curves.csv (one row per rollout), checkpoints/model_<timesteps>_steps.zip, model.zip
resume: rigid-env train --out <folder> --resume [--timesteps <new total>] continues from the
  last complete checkpoint with the saved configs (no other option may be given; a run killed
  before its first checkpoint starts again from scratch); --force replaces a run in --out
envs: --num-envs N episodes at once; the central mode steps them in one numpy-batched env
  (--vec auto/batched), or in SB3's DummyVecEnv / SubprocVecEnv (--vec dummy / subproc)
curves: rigid-env curves --run LABEL=<folder> [LABEL=<folder> ...] --out curves.png
evaluate a model: rigid-env evaluate --policy ppo:<folder>/model.zip
exit status: 0 done, 2 bad options or a taken or locked --out, 3 I/O error, 130 interrupted
"""
    + _SECURITY_NOTE
)


def _curves(ns: argparse.Namespace) -> int:
    import json

    from rigid_env.agents.curves import plot_curves, summarize_curves

    runs: dict[str, list[str]] = {}
    for item in ns.run:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise ValueError(f"--run must be LABEL=FOLDER, got {item!r}")
        runs.setdefault(label, []).append(path)
    try:
        png = plot_curves(ns.out, runs, title=ns.title)
        summary = summarize_curves(runs)
    except FileNotFoundError as exc:
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {png}")
    for label, s in summary.items():
        n = len(s["runs"])
        print(
            f"{label:24s} {n} run(s)  final task return {s['final_task_return_mean']:.3f} "
            f"+- {s['final_task_return_std']:.3f}  search time {s['final_search_time_s_mean']:.2f} "
            f"+- {s['final_search_time_s_std']:.2f} s"
        )
    if ns.json:
        path = Path(ns.json)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(summary, indent=2) + "\n")
        print(f"wrote {path}")
    return 0


_TRAIN_RUN_OPTIONS = ("resume", "force", "no_progress", "verbose")


def _missing_rl_packages() -> list[str]:
    """The packages of the ``rl`` extra that are not installed."""
    import importlib.util

    names = {"stable_baselines3": "stable-baselines3", "torch": "torch"}
    return [pip for mod, pip in names.items() if importlib.util.find_spec(mod) is None]


def _stored_algo(folder: str) -> str | None:
    """The ``train.algo`` of ``folder``'s config.json (a MAPPO/IPPO run's), or None where there is
    none to read (an SB3 run stores none; a missing or damaged file is the loader's to report)."""
    import json

    try:
        algo = json.loads((Path(folder) / "config.json").read_text())["train"]["algo"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return algo if isinstance(algo, str) else None


def _train_configs(ns: argparse.Namespace, cfg_cls: type, load: Any) -> tuple[Any, ...] | None:
    """``train``'s four configs: with ``--resume``, ``load(out)``'s run config (only
    ``--timesteps`` may change; None, reported, when there is nothing to resume) and None for
    the rest (the run's saved ones); else ``cfg_cls`` and the scenario, estimator and reward
    from the options."""
    import dataclasses

    if not ns.resume:
        scenario = scenario_from_options(ns)
        return (
            dataclass_from_options(cfg_cls, ns),
            scenario,
            _estimator_from_options(ns, scenario),
            dataclass_from_options(RewardConfig, ns, prefix="reward_"),
        )
    if not hasattr(ns, "out"):
        raise ValueError("--resume needs --out, the folder of the run to continue")
    allowed = {"out", "timesteps", "func", "command", "algo", *_TRAIN_RUN_OPTIONS}
    extra = sorted(k for k in vars(ns) if k not in allowed)
    if extra:
        flags = ", ".join("--" + k.replace("_", "-") for k in extra)
        raise ValueError(
            f"with --resume the saved config.json is used; only --timesteps may change, got {flags}"
        )
    try:
        saved = load(ns.out)
    except FileNotFoundError as exc:  # nothing to resume: a usage error
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return None
    cfg = dataclasses.replace(
        saved, out=ns.out, timesteps=getattr(ns, "timesteps", saved.timesteps)
    )
    return cfg, None, None, None


def _train(ns: argparse.Namespace, argv: Sequence[str] | None) -> int:

    if not hasattr(ns, "algo") and getattr(ns, "resume", False) and hasattr(ns, "out"):
        stored = _stored_algo(ns.out)  # --resume without --algo: the run's own
        if stored in ("mappo", "ippo"):
            ns.algo = stored
    if getattr(ns, "algo", "ppo") != "ppo":
        return _train_marl(ns, argv)
    if hasattr(ns, "critic_arch"):
        raise ValueError("--critic-arch is an option of --algo mappo|ippo (PPO's net_arch is both)")
    if hasattr(ns, "value_norm"):
        raise ValueError("--value-norm is an option of --algo mappo|ippo")
    missing = _missing_rl_packages()
    if missing:
        print(
            f"rigid-env: error: train needs the rl extra ({', '.join(missing)} not installed); "
            'install it with: pip install "rigid-env[rl]" (in a checkout: pip install -e ".[rl]")',
            file=sys.stderr,
        )
        return EXIT_USAGE
    from rigid_env.agents.ppo import TrainConfig, load_run_config, train

    command = ["rigid-env", *(argv if argv is not None else sys.argv[1:])]
    configs = _train_configs(ns, TrainConfig, lambda out: load_run_config(out)[0])
    if configs is None:
        return EXIT_USAGE
    cfg, scenario, estimator, reward = configs
    try:
        res = train(
            cfg,
            scenario,
            estimator,
            reward,
            resume=ns.resume,
            force=ns.force,
            progress=not ns.no_progress,
            verbose=ns.verbose,
            command=command,
        )
    except FileNotFoundError as exc:  # only --resume without a run folder
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"mode              {cfg.mode}")
    print(f"timesteps         {res.num_timesteps}")
    if res.env_steps:
        print(f"env steps/s       {res.env_steps_per_s:.1f}")
    else:
        print("env steps/s       - (the run had already reached its timesteps)")
    if res.model_path is None:
        print(f"interrupted; continue with: rigid-env train --out {res.out} --resume")
        return EXIT_INTERRUPTED
    print(f"wrote             {res.model_path}")
    return EXIT_OK


def _train_marl(ns: argparse.Namespace, argv: Sequence[str] | None) -> int:
    """``rigid-env train --algo mappo|ippo``: :func:`rigid_env.agents.marl.train_marl`."""
    import dataclasses
    import importlib.util

    missing = [m for m in ("torch", "torchrl", "tensordict") if importlib.util.find_spec(m) is None]
    if missing:
        print(
            f"rigid-env: error: --algo {ns.algo} needs the marl extra ({', '.join(missing)} not "
            'installed); install it with: pip install "rigid-env[marl]"',
            file=sys.stderr,
        )
        return EXIT_USAGE
    from rigid_env.agents.marl import MarlConfig, load_marl_run_config, train_marl
    from rigid_env.agents.ppo import TrainConfig

    marl_fields = {f.name for f in dataclasses.fields(MarlConfig)}
    ppo_only = sorted(k for k in given_options(TrainConfig, ns) if k not in marl_fields)
    if ppo_only:
        flags = ", ".join("--" + k.replace("_", "-") for k in ppo_only)
        raise ValueError(f"{flags}: option(s) of --algo ppo, not of --algo {ns.algo}")
    command = ["rigid-env", *(argv if argv is not None else sys.argv[1:])]

    def load(out: str) -> Any:
        saved = load_marl_run_config(out)[0]
        if saved.algo != ns.algo:
            raise ValueError(f"the run in {out} is --algo {saved.algo}, not {ns.algo}")
        return saved

    configs = _train_configs(ns, MarlConfig, load)
    if configs is None:
        return EXIT_USAGE
    cfg, scenario, estimator, reward = configs
    try:
        res = train_marl(
            cfg,
            scenario,
            estimator,
            reward,
            resume=ns.resume,
            force=ns.force,
            progress=not ns.no_progress,
            command=command,
        )
    except FileNotFoundError as exc:
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    print(f"algo              {cfg.algo}")
    print(f"env steps         {res.env_steps_total}")
    if res.env_steps:
        print(f"env steps/s       {res.env_steps_per_s:.1f}")
    else:
        print("env steps/s       - (the run had already reached its timesteps)")
    if res.model_path is None:
        print(f"interrupted; continue with: rigid-env train --algo {cfg.algo} --out {res.out} "
              "--resume")  # fmt: skip
        return EXIT_INTERRUPTED
    print(f"wrote             {res.model_path}")
    return EXIT_OK


def _export(ns: argparse.Namespace) -> int:
    missing = _missing_rl_packages()
    if missing:
        print(
            f"rigid-env: error: export needs the rl extra ({', '.join(missing)} not installed); "
            'install it with: pip install "rigid-env[rl,export]"',
            file=sys.stderr,
        )
        return EXIT_USAGE
    from rigid_env.agents.export import export_onnx

    try:
        res = export_onnx(ns.model, ns.onnx, force=ns.force, check=ns.check, opset=ns.opset)
    except ImportError as exc:
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as exc:  # onnxruntime's actions differ from torch's: nothing written
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return EXIT_EPISODE_FAILED
    print(f"model             {res.model} ({res.mode} mode)")
    print(f"input             observation: float32 (batch, {res.obs_dim})")
    shape = "(batch, num_uavs)" if res.mode == "central" else "(batch,)"
    print(f"output            action: int64 heading indices {shape}")
    if res.checked:
        print(f"checked           onnxruntime = torch on {res.checked} observations")
    else:
        print("checked           - (onnxruntime not installed, or --check 0)")
    print(f"wrote             {res.path}")
    return EXIT_OK


_EXPORT_EPILOG = """\
the graph: input "observation", float32 (batch, D), the env observation the model was trained
  on (D = 6 I + 7, plus G^2 with --observation likelihood; central: one row per team, shared:
  one row per UAV, its per-agent observation with --agent-id's identity); output "action",
  int64 heading indices (central: (batch, I), shared: (batch,)): the policy's deterministic
  action, model.predict(obs, deterministic=True)
needs the export extra: pip install "rigid-env[export]" (onnx; onnxruntime for the check)
exit status: 0 written, 1 onnxruntime's actions differ from torch's (nothing written), 2 bad
  options, an existing --onnx without --force, a model that does not load, onnx not installed,
  3 I/O error or a missing model
"""


def _add_export_parser(sub: Any) -> None:
    x = sub.add_parser(
        "export",
        help="export a trained PPO policy's deterministic action to ONNX (onnxruntime)",
        description="Export the deterministic action of a rigid-env train model (a run "
        "folder's model.zip, or a model zip) to ONNX, for a UAV's companion computer; the "
        "exported graph is checked against the torch policy in onnxruntime.",
        epilog=_EXPORT_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    x.add_argument("model", help="a run folder of rigid-env train, or a model zip")
    x.add_argument("--onnx", required=True, metavar="OUT.onnx", help="the ONNX file to write")
    x.add_argument("--force", action="store_true", help="replace an existing --onnx file")
    x.add_argument(
        "--check",
        type=int,
        default=100,
        help="observations on which onnxruntime's actions are compared with torch's "
        "(default 100; 0: none)",
    )
    x.add_argument("--opset", type=int, help="ONNX opset (default: torch's)")
    x.set_defaults(func=_export)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="rigid-env",
        description="UAV-team RSS target localization: environments, planners, benchmarks.",
        epilog="exit codes:\n"
        + "".join(f"  {code:<4d}{text}\n" for code, text in EXIT_CODES.items())
        + _SECURITY_NOTE,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    from rigid_env import __version__

    p.add_argument("--version", action="version", version=f"rigid-env {__version__}")
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("demo", help="run one episode, print a summary, write a PNG (and GIF)")
    d.add_argument("--out", default="out/demo", help="output folder (default: out/demo)")
    from rigid_env.baselines import available_policies

    d.add_argument(
        "--policy",
        default="rsv",
        metavar="{" + ",".join(available_policies()) + "}",
        help="a planner of rigid_env.baselines.PLANNERS (default: rsv; see rigid-env evaluate "
        "--help)",
    )
    d.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    d.add_argument("--no-gif", dest="gif", action="store_false", help="skip the GIF")
    d.add_argument("--frame-every", type=int, default=5, help="epochs between GIF frames")
    d.add_argument("--likelihood", action="store_true", help="draw the likelihood surface")
    add_scenario_options(d)
    d.set_defaults(func=_demo)

    su = sub.add_parser(
        "suite",
        help="every reference policy (and trained models) on every scenario: a leaderboard",
        description="Evaluate the reference policies (the cheating oracle, random, straight, "
        "fim, rsv and two rsv variants) and every model under --models on every scenario of "
        "rigid_env.SCENARIOS (one rigid-env evaluate per scenario, into OUT/<scenario>/), then "
        "write OUT/leaderboard.json, OUT/README.md and OUT/scores.png: T80, success at 60 s, "
        "final RMSE, decision time and the normalised score (1 = oracle, 0 = random), with "
        "95 %% intervals.",
    )
    su.add_argument("--out", default="out/suite", help="output folder (default: out/suite)")
    su.add_argument(
        "--scenario",
        action="append",
        choices=sorted(SCENARIOS),
        help="a scenario id (repeatable; default: every one); --resume may add scenarios (give "
        "the stored ones too), not drop them",
    )
    su.add_argument(
        "--policy",
        action="append",
        help="a further policy for every scenario, as rigid-env evaluate's --policy (repeatable)",
    )
    su.add_argument(
        "--models",
        help="folder of trained models MODELS/<scenario>/<run>/model.zip, run as ppo-<run> "
        "(security: loading a model file from someone else can run code; see README)",
    )
    su.add_argument(
        "--selection",
        help="folder of rigid-env select: a scenario's learned entry is the run picked there on "
        "validation episodes, not the best on the leaderboard's own",
    )
    su.add_argument(
        "--episodes",
        type=int,
        help="episodes per policy (default 250; at most 1,000,000); --resume may add episodes "
        "(only they run), not drop them",
    )
    su.add_argument("--seed", type=int, help="base seed of the episodes (default 0)")
    su.add_argument(
        "--workers",
        type=int,
        help="parallel episodes (default: os.cpu_count(); never more than a scenario's episodes; "
        "at most 4 per core)",
    )
    _add_backend(su)
    su.add_argument(
        "--resume",
        action="store_true",
        help="continue the suite in --out with its stored options (a different one is refused, "
        "but --scenario may add scenarios, --episodes add episodes, --selection change)",
    )
    su.add_argument(
        "--force",
        action="store_true",
        help="replace the suite in --out (only a folder that rigid-env suite wrote)",
    )
    su.add_argument("--no-progress", action="store_true", help="no progress bar")
    su.set_defaults(func=_suite)

    # the base seeds are rigid_env/evaluation/config.py's *_BASE_SEED (not imported here: that
    # loads the harness in every command; tests/test_selection.py checks the text)
    se = sub.add_parser(
        "select",
        help="pick each scenario's learned run on validation episodes (for suite --selection)",
        description="Evaluate every trained run under --models (MODELS/<scenario>/<run>/"
        "model.zip as ppo-<run>, model.pt as marl-<run>) on validation episodes (base seed "
        "2: neither the leaderboard's 0 nor the held-out's 1), one rigid-env evaluate per "
        "scenario into OUT/<scenario>/, and write OUT/<scenario>/selection.json: each run's "
        "validation T80, the picked run (the lowest T80; ties: the higher success rate at "
        "60 s, then the label) and per method (the label without -s<seed>) the mean and std "
        "over its seeds. rigid-env suite --selection OUT then puts the picked run on the "
        "leaderboard.",
    )
    se.add_argument(
        "--models",
        help="folder of trained runs MODELS/<scenario>/<run>/model.zip (required unless "
        "--resume; security: loading a model file from someone else can run code; see README)",
    )
    se.add_argument("--out", default="out/select", help="output folder (default: out/select)")
    se.add_argument(
        "--scenario",
        action="append",
        choices=sorted(SCENARIOS),
        help="a scenario id (repeatable; default: every one with a run under --models); "
        "--resume may add scenarios (give the stored ones too), not drop them",
    )
    se.add_argument(
        "--episodes",
        type=int,
        help="validation episodes per run (default 100; at most 1,000,000); --resume may add "
        "episodes (the stored ones are kept, the picks made again on all), not drop them",
    )
    se.add_argument(
        "--handoff",
        action="append",
        metavar="PLANNER",
        help="also evaluate the picked run handing off to this planner once the estimate's "
        "Cramer-Rao radius is at most 50 m (label <run>+PLANNER; e.g. fim; repeatable), and "
        "pick again among the runs and these variants; --resume may add planners",
    )
    se.add_argument(
        "--workers",
        type=int,
        help="parallel episodes (default: os.cpu_count(); never more than a scenario's episodes; "
        "at most 4 per core)",
    )
    _add_backend(se)
    se.add_argument(
        "--resume",
        action="store_true",
        help="continue the selection in --out with its stored options (a different one is refused)",
    )
    se.add_argument(
        "--force",
        action="store_true",
        help="replace the selection in --out (only a folder that rigid-env select wrote)",
    )
    se.add_argument("--no-progress", action="store_true", help="no progress bar")
    se.set_defaults(func=_select)

    w = sub.add_parser(
        "warmup",
        help="compile every numba kernel into numba's cache (once after install; ~30 s)",
        description="Run every kernel of the envs and planners once, so that numba compiles "
        "them and writes its cache; later processes load them in well under a second.",
    )
    w.set_defaults(func=_warmup)

    b = sub.add_parser("bench", help="benchmarks that write their figures to files")
    b.add_argument("what", choices=["env", "planners", "vector", "train", "compare"])
    b.add_argument(
        "--out",
        default="out/bench",
        help="output folder (default: out/bench; the committed numbers in results/bench are "
        "written only when asked for with --out results/bench)",
    )
    b.add_argument(
        "--steps",
        type=int,
        help="env steps per measurement (env, default 20000); env steps per case (train, "
        "default 16384)",
    )
    b.add_argument(
        "--accuracy-episodes", type=int, default=5, help="episodes for the estimator check (env)"
    )
    b.add_argument("--quick", action="store_true", help="a small, fast run (planners)")
    b.add_argument(
        "--base",
        help="compare: the git revision to time against this checkout (required by compare)",
    )
    b.add_argument("--rounds", type=int, default=7, help="compare: alternating rounds (default: 7)")
    b.add_argument(
        "--num-envs-compare",
        dest="compare_num_envs",
        type=int,
        default=1024,
        help="compare: the batched env's size (default: 1024)",
    )
    b.add_argument(
        "--no-startup",
        dest="startup",
        action="store_false",
        help="skip timing a new process's first step with a cold and a warm numba cache (env)",
    )
    add_scenario_options(b)
    b.set_defaults(func=_bench)

    e = sub.add_parser(
        "evaluate",
        help="Monte Carlo evaluation of planners: records, summary table, the paper's figures",
        description="Run every policy on the same episode seeds (common random numbers), in "
        "parallel, writing each episode as it finishes; then merge the records, print the "
        "summary table and draw the figures. With no options: the paper's experiment.",
        epilog=_EVALUATE_EPILOG.replace("{planners}", _planner_help().rstrip("\n")),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    e.add_argument(
        "--policy",
        action="append",
        metavar="SPEC",
        help="[LABEL=]NAME[:KEY=VALUE,...], repeatable (default: the paper's five; see below)",
    )
    e.add_argument(
        "--episodes",
        type=int,
        help="Monte Carlo episodes per policy (default: 250; at most 1,000,000, and "
        "episodes * policies * (horizon + 1) at most 10,000,000)",
    )
    e.add_argument("--seed", type=int, help="base seed of the episode seeds (default: 0)")
    e.add_argument(
        "--timing-episodes",
        type=int,
        help="episodes per policy with the literal solvers, run one at a time, for the "
        "decision-time figure (default: 1; 0: none)",
    )
    e.add_argument(
        "--timing-horizon-epochs",
        type=int,
        help="horizon of the timing episodes (default: 40 epochs; 0: the scenario's); the "
        "literal Full SVD and R take seconds per decision beyond about 100 measurements",
    )
    e.add_argument(
        "--report-times",
        type=float,
        nargs="+",
        metavar="S",
        help="times [s] of the success rates in the summary (default: 30 60 120)",
    )
    e.add_argument(
        "--bootstrap-samples", type=int, help="bootstrap resamples of the CIs (default: 2000)"
    )
    e.add_argument("--out", help="output folder (default: a new out/evaluate-<date>-<time>)")
    e.add_argument(
        "--workers",
        type=int,
        help="parallel episodes (default: os.cpu_count(); never more than the episodes to run; "
        "1: in-process; at most 4 per core); each policy's first episode runs alone first, to "
        "compile the kernels once",
    )
    _add_backend(e)
    e.add_argument(
        "--resume",
        action="store_true",
        help="continue the interrupted run in --out with its stored options (a different one "
        "is refused, but --policy may append policies and --episodes add episodes: only "
        "theirs run; a stored dotted-path --policy runs only when given again)",
    )
    e.add_argument(
        "--force",
        action="store_true",
        help="replace an earlier evaluation in --out (never a train run's or a suite's folder)",
    )
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_scenario_options(e)
    add_dataclass_options(e, EstimatorConfig, prefix="estimator_", title="estimator")
    e.set_defaults(func=_evaluate)

    from rigid_env.agents.ppo import (
        TrainConfig,  # imports no stable-baselines3 (that waits for _train)
    )

    t = sub.add_parser(
        "train",
        help="train PPO agents (stable-baselines3; needs the rl extra)",
        description="Train PPO on the search scenario in the central or the shared mode, with "
        "a progress bar, TensorBoard logs, checkpoints and --resume.",
        epilog=_TRAIN_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    t.add_argument(
        "--reward",
        dest="reward_kind",
        choices=list(REWARD_KINDS),
        default=argparse.SUPPRESS,
        help="the reward's kind (short for --reward-kind; default: 'rigidity')",
    )
    t.add_argument(
        "--algo",
        choices=("ppo", "mappo", "ippo"),
        default=argparse.SUPPRESS,
        help="ppo (the default): stable-baselines3 PPO (--mode central|shared); mappo, ippo: "
        "TorchRL's PPO loss on the batched multi-agent env, one actor shared by the UAVs (extra "
        "marl; timesteps are env steps; rigid_env.agents.marl.MarlConfig's defaults: 512 envs, "
        "32-step rollouts, minibatches of 2048, 10 epochs, learning rate 5e-4, --agent-id onehot, "
        "episodes that run the horizon; with --reward sparse they learn the team of 4, "
        "docs/method.md section 8b); with --resume, the "
        "run's own",
    )
    t.add_argument(
        "--critic-arch",
        type=_parser_for(tuple[int, ...], "critic-arch")[0],
        metavar="JSON",
        default=argparse.SUPPRESS,
        help="--algo mappo|ippo: hidden layers of the critic, e.g. '[64, 64]' (the default)",
    )
    vn_type, vn_kw = _parser_for(bool, "value-norm")
    t.add_argument(
        "--value-norm",
        type=vn_type,
        default=argparse.SUPPRESS,
        help="--algo mappo|ippo: the critic on value targets normalised by their running mean "
        "and std (default: true; rigid_env.agents.marl.MarlConfig.value_norm)",
        **vn_kw,
    )
    t.add_argument("--resume", action="store_true", help="continue the run in --out")
    t.add_argument(
        "--force",
        action="store_true",
        help="replace the run in --out (removes only the files a run writes)",
    )
    t.add_argument("--no-progress", action="store_true", help="no progress bar")
    t.add_argument("--verbose", type=int, default=0, help="SB3 verbosity (1: its log table)")
    add_dataclass_options(t, TrainConfig, title="training (TrainConfig)")
    t.add_argument(
        "--num-envs",
        dest="n_envs",
        type=int,
        default=argparse.SUPPRESS,
        help="the same as --n-envs (Gymnasium's name)",
    )
    add_scenario_options(t)
    add_dataclass_options(t, EstimatorConfig, prefix="estimator_", title="estimator")
    add_dataclass_options(t, RewardConfig, prefix="reward_", title="reward")
    t.set_defaults(func=_train)

    c = sub.add_parser(
        "curves",
        help="training curves of rigid-env train runs (seed mean and min-max band) as a PNG",
    )
    c.add_argument(
        "--run",
        nargs="+",
        action="extend",
        required=True,
        metavar="LABEL=FOLDER",
        help="a run folder and its label; folders with the same label are seeds of one curve",
    )
    c.add_argument("--out", default="out/curves.png", help="the PNG (default: out/curves.png)")
    c.add_argument("--json", help="also write the final values and throughput per label here")
    c.add_argument(
        "--title",
        help="the figure's title (default: 'PPO training: mean over seeds, band = min to max')",
    )
    c.set_defaults(func=_curves)
    _add_export_parser(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    ns = parser.parse_args(argv)
    if getattr(ns, "frame_every", 1) < 1:
        parser.error(f"--frame-every must be >= 1, got {ns.frame_every}")
    try:
        if ns.func is _evaluate:
            return _evaluate(ns, argv)
        if ns.func is _train:
            return _train(ns, argv)
        if ns.func is _suite:
            return _suite(ns, argv)
        if ns.func is _select:
            return _select(ns, argv)
        if ns.func is _bench:
            return _bench(ns, argv)
        return int(ns.func(ns))
    except (ValueError, FileExistsError) as exc:
        # bad config values, a taken or locked folder: one clear line, not a traceback
        print(f"rigid-env: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:  # read-only or full disk, a missing file: not "an episode failed"
        hint = ""
        missing = isinstance(exc, (FileNotFoundError, ConnectionError))  # nothing written
        if (
            ns.func in (_evaluate, _train, _suite, _select)
            and getattr(ns, "out", None)
            and not missing
        ):
            hint = f" (once fixed, continue with --resume --out {ns.out})"
        print(f"rigid-env: error: {exc}{hint}", file=sys.stderr)
        return EXIT_IO
    except KeyboardInterrupt:
        print("rigid-env: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    raise SystemExit(main())
