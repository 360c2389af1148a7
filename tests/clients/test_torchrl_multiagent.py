"""The batched multi-agent TorchRL view (rigid_env.torchrl.RSSMultiAgentEnv): TorchRL's spec
checker, bit-identity with the PettingZoo env (alone, in a batch, on 1 and 2 threads, across
autoresets), partial resets, and the BenchMARL task through BenchMARL's own Experiment."""

from __future__ import annotations

import numpy as np
import pytest

torchrl = pytest.importorskip("torchrl", reason="TorchRL is not installed (extra: marl)")
torch = pytest.importorskip("torch")

from torchrl.envs.utils import check_env_specs  # noqa: E402

import rigid_env  # noqa: E402
from rigid_env.core.kernels import numba_threads_available  # noqa: E402
from rigid_env.envs.scenarios import SCENARIOS  # noqa: E402
from rigid_env.torchrl import GROUP, RSSMultiAgentEnv  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning", "ignore::UserWarning")

TEAM = "rigid_env/RSSSearchTeam-v0"


@pytest.mark.parametrize("agent_id", ["none", "onehot"])
@pytest.mark.parametrize("continuous", [False, True], ids=["discrete", "continuous"])
def test_check_env_specs(agent_id: str, continuous: bool) -> None:
    env = RSSMultiAgentEnv(
        TEAM, num_envs=3, horizon_epochs=4, agent_id=agent_id, continuous_actions=continuous
    )
    check_env_specs(env)
    env.set_seed(0)
    td = env.rollout(9, break_when_any_done=False)  # crosses two autoresets
    assert td.batch_size == torch.Size([3, 9])
    D = 6 * 4 + 7 + (4 if agent_id == "onehot" else 0)
    assert td[GROUP, "observation"].shape == (3, 9, 4, D)
    assert td["state"].shape == (3, 9, 31)
    assert td["next", GROUP, "reward"].shape == (3, 9, 4, 1)
    assert td["next", "truncated"][:, 3].all() and td["next", "truncated"][:, 7].all()
    # the per-agent flags are the env's, broadcast
    torch.testing.assert_close(
        td["next", GROUP, "done"], td["next", "done"].unsqueeze(-2).expand(3, 9, 4, 1)
    )


def _pettingzoo_rollout(seed: int, actions: np.ndarray, **kw: object) -> list[tuple]:
    """(observations, reward, terminated, truncated) of each step of a PettingZoo env, reset
    with ``seed`` first and without a seed (continuing its generator) after each end."""
    env = SCENARIOS[TEAM].parallel_env(**kw)
    obs, _ = env.reset(seed=seed)
    out = []
    for a in actions:
        obs, rew, term, trunc, _ = env.step({f"uav_{i}": int(x) for i, x in enumerate(a)})
        stacked = np.stack([obs[f"uav_{i}"] for i in range(4)])
        out.append((stacked, rew["uav_0"], term["uav_0"], trunc["uav_0"]))
        if term["uav_0"] or trunc["uav_0"]:
            env.reset()
    return out


@pytest.mark.parametrize("num_threads", [1, 2])
@pytest.mark.parametrize("num_envs", [1, 3])
def test_episodes_equal_the_pettingzoo_env(num_envs: int, num_threads: int) -> None:
    if num_threads > numba_threads_available():
        pytest.skip("needs 2 numba threads")
    kw = {"horizon_epochs": 5, "terminate_on_success": True, "agent_id": "onehot"}
    env = RSSMultiAgentEnv(TEAM, num_envs=num_envs, num_threads=num_threads, **kw)
    env.set_seed(11)
    rng = np.random.default_rng(0)
    steps = 12
    actions = rng.integers(0, env.config.num_headings, size=(steps, num_envs, 4))
    td = env.reset()
    got = []
    for t in range(steps):
        td[GROUP, "action"] = torch.from_numpy(actions[t])
        full, td = env.step_and_maybe_reset(td)  # td: the next step's input, reset if ended
        got.append(full["next"])
    for b in range(num_envs):
        want = _pettingzoo_rollout(11 + b, actions[:, b], **kw)
        for t in range(steps):
            obs, r, term, trunc = want[t]
            np.testing.assert_array_equal(got[t][GROUP, "observation"][b].numpy(), obs)
            assert got[t][GROUP, "reward"][b, 0, 0].item() == np.float32(r)
            assert bool(got[t]["terminated"][b]) == term
            assert bool(got[t]["truncated"][b]) == trunc


def test_partial_reset_and_stepping_an_ended_env() -> None:
    env = RSSMultiAgentEnv(TEAM, num_envs=2, horizon_epochs=3)
    env.set_seed(5)
    td = env.reset()
    for _ in range(3):
        td = env.rand_action(td)
        td = env.step(td)["next"].update({GROUP: {"action": td[GROUP, "action"]}})
    assert td["done"].all()
    with pytest.raises(RuntimeError, match="ended"):
        env.step(env.rand_action(td))
    before = env.sim.positions.copy()
    mask = torch.tensor([[True], [False]])
    td.set("_reset", mask)
    env.reset(td)
    assert env.sim.epoch.tolist() == [0, 3]  # only sub-env 0 restarted
    np.testing.assert_array_equal(env.sim.positions[1], before[1])


def test_no_copy_per_agent_of_the_observation() -> None:
    env = RSSMultiAgentEnv(TEAM, num_envs=4)
    td = env.reset()
    obs = td[GROUP, "observation"]
    assert obs.is_contiguous() and obs.dtype == torch.float32
    # one array for every env and agent (a view of the simulation's output, not a stack)
    assert obs.untyped_storage().nbytes() == obs.numel() * 4


def test_bad_input_is_refused() -> None:
    with pytest.raises(ValueError, match="num_envs"):
        RSSMultiAgentEnv(TEAM, num_envs=0)
    with pytest.raises(ValueError, match="scenario must be a registered id"):
        RSSMultiAgentEnv("rigid_env/Nope-v0")
    with pytest.raises(ValueError, match="agent_id"):
        RSSMultiAgentEnv(TEAM, agent_id="name")
    env = RSSMultiAgentEnv(TEAM, num_envs=2)
    td = env.reset()
    td[GROUP, "action"] = torch.full((2, 4), 41, dtype=torch.int64)
    with pytest.raises(ValueError, match=r"\[0, 41\)"):
        env.step(td)


def test_registry_ids_and_configs_are_accepted() -> None:
    env = RSSMultiAgentEnv(SCENARIOS[TEAM].config(), num_envs=1, num_uavs=3)
    assert env.n_agents == 3
    assert RSSMultiAgentEnv(rigid_env.ENV_ID).n_agents == 2


ISSUE23 = [
    "rigid_env/RSSSearchMismatch-v0",
    "rigid_env/RSSSearchMoving-v0",
    "rigid_env/RSSSearchAltitude-v0",
    "rigid_env/RSSSearchUnknownPower-v0",
    "rigid_env/RSSSearchUnknownExponent-v0",
]


@pytest.mark.parametrize("scenario_id", ISSUE23)
def test_a_scenario_id_gives_the_gym_views_configs_and_episodes(scenario_id: str) -> None:
    """An id: its config and its estimator (the unknown power's too), as Gymnasium's registry
    gives them; the episodes (true channel, moving target) equal the PettingZoo env's."""
    import gymnasium as gym

    env = RSSMultiAgentEnv(scenario_id, num_envs=2, horizon_epochs=6)
    sim = gym.make(scenario_id, horizon_epochs=6).unwrapped.sim
    assert env.sim.scenario == sim.scenario
    assert env.sim.estimator_config == sim.estimator_config
    given = RSSMultiAgentEnv(scenario_id, estimator={"grid_spacing_m": 25.0})
    assert given.sim.estimator_config.transmit_power == "known"  # a given estimator replaces
    env.set_seed(3)
    rng = np.random.default_rng(1)
    actions = rng.integers(0, env.config.num_headings, size=(6, 2, env.n_agents))
    td = env.reset()
    got = []
    for t in range(6):
        td[GROUP, "action"] = torch.from_numpy(actions[t])
        full, td = env.step_and_maybe_reset(td)
        got.append(full["next"])
    for b in range(2):
        penv = SCENARIOS[scenario_id].parallel_env(horizon_epochs=6)
        penv.reset(seed=3 + b)
        for t in range(6):
            obs, rew, *_ = penv.step({f"uav_{i}": int(x) for i, x in enumerate(actions[t, b])})
            want = np.stack([obs[f"uav_{i}"] for i in range(env.n_agents)])
            np.testing.assert_array_equal(got[t][GROUP, "observation"][b].numpy(), want)
            assert got[t][GROUP, "reward"][b, 0, 0].item() == np.float32(rew["uav_0"])


benchmarl = pytest.importorskip("benchmarl", reason="BenchMARL is not installed (extra: marl)")


def test_benchmarl_tasks_match_the_registry() -> None:
    from rigid_env.benchmarl import RigidEnvTask, task_name

    assert [t.name for t in RigidEnvTask] == [task_name(s) for s in SCENARIOS]
    task = RigidEnvTask[task_name(TEAM)].get_task()
    assert task.scenario_id == TEAM
    env = task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")()
    assert task.group_map(env) == {"agents": ["uav_0", "uav_1", "uav_2", "uav_3"]}
    assert task.max_steps(env) == 200
    assert "state" in task.state_spec(env)
    assert "state" not in task.observation_spec(env)
    # the unknown-power task's env estimates the power (the scenario's estimator fields)
    unknown = RigidEnvTask[task_name("rigid_env/RSSSearchUnknownPower-v0")].get_task()
    env = unknown.get_env_fun(num_envs=1, continuous_actions=False, seed=0, device="cpu")()
    assert env.sim.estimator_config.transmit_power == "unknown"


@pytest.mark.parametrize("algo", ["mappo", "ippo"])
def test_benchmarl_experiment_runs(algo: str, tmp_path: object) -> None:
    from benchmarl.algorithms import IppoConfig, MappoConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models.mlp import MlpConfig

    from rigid_env.benchmarl import RigidEnvTask

    task = RigidEnvTask.RSS_SEARCH_TEAM_V0.get_task(
        config={"agent_id": "onehot", "horizon_epochs": 8}
    )
    ec = ExperimentConfig.get_from_yaml()
    ec.max_n_frames = 2 * 256
    ec.on_policy_collected_frames_per_batch = 256
    ec.on_policy_n_envs_per_worker = 32
    ec.on_policy_n_minibatch_iters = 1
    ec.on_policy_minibatch_size = 128
    ec.loggers = []
    ec.evaluation = False
    ec.checkpoint_interval = 0
    ec.checkpoint_at_end = False
    ec.create_json = False
    ec.render = False
    ec.save_folder = str(tmp_path)
    ec.sampling_device = ec.train_device = ec.buffer_device = "cpu"
    algo_cfg = {"mappo": MappoConfig, "ippo": IppoConfig}[algo].get_from_yaml()
    mlp = MlpConfig.get_from_yaml()
    exp = Experiment(
        task=task,
        algorithm_config=algo_cfg,
        model_config=mlp,
        critic_model_config=mlp,
        seed=0,
        config=ec,
    )
    exp.run()
    assert exp.n_iters_performed == 2
    assert exp.total_frames == 512
