"""BenchMARL integration (torchrl_hgat.benchmarl): the compatibility aliases, the tasks, HgatConfig in Experiments."""
import csv
import importlib.util

import pytest
import torch

if importlib.util.find_spec("benchmarl") is None:  # not importorskip: a failing `import benchmarl` must fail here
    pytest.skip("BenchMARL is not installed (pip install --no-deps benchmarl==1.5.2)", allow_module_level=True)

import torchrl.collectors  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torchrl.data import Categorical  # noqa: E402
from torchrl.envs import Compose, TransformedEnv  # noqa: E402
from torchrl.modules import QValueModule  # noqa: E402

from torchrl_hgat.benchmarl import HgatConfig, TorchrlHgatTask, VmasEntityTask, _compat, load_hgat_weights  # noqa: E402
from torchrl_hgat.benchmarl.model import Hgat  # noqa: E402
from torchrl_hgat.modules import HGATQNet  # noqa: E402

from benchmarl.algorithms import IppoConfig, IqlConfig, MappoConfig, MasacConfig, QmixConfig  # noqa: E402
from benchmarl.experiment import Experiment, ExperimentConfig  # noqa: E402

SMALL_UAV = {"n_uavs": 3, "n_pois": 6, "episode_length": 10}


def uav_task(**config):
    task = TorchrlHgatTask.UAV_RECON.get_task()
    task.config.update({**SMALL_UAV, **config})
    return task


def experiment(task, algorithm, model, folder, iters=2, loggers=()):
    """A BenchMARL Experiment at tiny sizes: 2 worlds, 40 frames per iteration, CSV logging into ``folder``."""
    c = ExperimentConfig.get_from_yaml()
    c.max_n_iters, c.loggers, c.checkpoint_interval, c.render = iters, list(loggers), 0, False
    c.evaluation, c.evaluation_interval, c.evaluation_episodes = True, 40, 2
    c.on_policy_collected_frames_per_batch, c.on_policy_n_envs_per_worker = 40, 2
    c.on_policy_n_minibatch_iters, c.on_policy_minibatch_size = 1, 20
    c.off_policy_collected_frames_per_batch, c.off_policy_n_envs_per_worker = 40, 2
    c.off_policy_n_optimizer_steps, c.off_policy_train_batch_size = 2, 16
    c.off_policy_memory_size, c.off_policy_init_random_frames = 200, 0
    folder.mkdir(parents=True, exist_ok=True)
    c.save_folder = str(folder)
    return Experiment(task=task, algorithm_config=algorithm.get_from_yaml(), model_config=model,
                      critic_model_config=model, seed=0, config=c)


def scalars(exp) -> dict:
    """``{name: [values]}`` of the CSV logger's scalars of ``exp``."""
    out = {}
    for path in exp.folder_name.rglob("scalars/*.csv"):
        with open(path) as f:
            out[path.stem] = [float(row[1]) for row in csv.reader(f)]
    return out


# -- the compatibility aliases, against the installed torchrl and BenchMARL ------------------------------------------

def test_sync_data_collector_alias():
    import benchmarl.experiment.experiment as bm_experiment

    assert torchrl.collectors.SyncDataCollector is torchrl.collectors.Collector
    assert bm_experiment.SyncDataCollector is torchrl.collectors.Collector
    assert _compat.alias_sync_data_collector() is False  # idempotent: already set


def test_q_value_module_alias_is_needed_and_enough():
    import benchmarl.algorithms.iql as iql
    import benchmarl.algorithms.qmix as qmix
    import benchmarl.algorithms.vdn as vdn

    assert iql.QValueModule is vdn.QValueModule is qmix.QValueModule is _compat.LenientQValueModule
    spec = Categorical(5, shape=(4,))  # a group's action leaf spec, [n_agents], as BenchMARL's IQL passes it
    keys = [("agents", "action"), ("agents", "action_value"), ("agents", "chosen_action_value")]
    td = TensorDict({("agents", "action_value"): torch.randn(10, 4, 5)}, batch_size=[10])
    with pytest.raises(RuntimeError, match="does not match expected shape"):  # torchrl 0.15 as it is
        QValueModule(action_value_key=keys[1], out_keys=keys, spec=spec, action_space=None)(td.clone())
    out = iql.QValueModule(action_value_key=keys[1], out_keys=keys, spec=spec, action_space=None)(td)
    assert torch.equal(out["agents", "action"], td["agents", "action_value"].argmax(-1))


# -- the tasks ---------------------------------------------------------------------------------------------------

def test_task_defaults_and_config():
    assert TorchrlHgatTask.UAV_RECON_DRGN.get_task().config["poi_distribution"] == "clustered"
    assert TorchrlHgatTask.PREDATOR_PREY.get_task().config["n_prey"] == 5
    with pytest.raises(TypeError):
        TorchrlHgatTask.UAV_RECON.get_task({"n_uavz": 3}).get_env_fun(1, False, 0, "cpu")
    with pytest.raises(ValueError, match="num_envs"):
        TorchrlHgatTask.UAV_RECON.get_task({"num_envs": 3}).get_env_fun(1, False, 0, "cpu")


def test_observation_holds_the_observed_poi():
    """The observation spec is ``(uav, "observation")`` only; moving PoI 0 into UAV 0's range fills its slot."""
    task = uav_task(n_uavs=2, n_pois=3)
    base = task.get_env_fun(1, False, 0, "cpu")()
    env = TransformedEnv(base, Compose(*task.get_env_transforms(base)))
    assert list(task.observation_spec(env).keys(True, True)) == [("uav", "observation")]
    uavs = torch.tensor([[[50.0, 50.0, 0.0, 0.0], [150.0, 150.0, 0.0, 0.0]]])
    far = torch.tensor([[[100.0, 100.0], [10.0, 190.0], [190.0, 10.0]]])
    near = far.clone()
    near[0, 0] = torch.tensor([55.0, 52.0])  # 5.4 from UAV 0: inside obs_range 15
    obs = []
    for pois in (far, near):
        td = TensorDict({("uav", "state"): uavs, ("poi", "state"): pois}, batch_size=[1])
        # TransformedEnv.reset keeps only the state_spec's keys of td, so the world is set on the base env and
        # read after one hovering step (action 4: no acceleration, zero velocity, so nobody moves)
        base.reset(td, set_state=True)
        hover = TensorDict({("uav", "action"): torch.full((1, 2), 4)}, batch_size=[1])
        obs.append(env.step(hover)["next", "uav", "observation"][0, 0])
    slot = slice(8, 10)  # own state (4), the other UAV (4), then PoI 0
    assert torch.equal(obs[0][slot], torch.zeros(2))
    assert torch.allclose(obs[1][slot], (near[0, 0] - 100.0) / 100.0)
    assert torch.equal(obs[0][10:], obs[1][10:])  # the other PoIs are unchanged (unobserved)


# -- HgatConfig in BenchMARL Experiments ---------------------------------------------------------------------------

@pytest.mark.parametrize("algorithm, loss_key", [(MappoConfig, "train_uav_loss_objective"), (IqlConfig, "train_uav_loss")])
def test_experiment_with_hgat_logs_metrics(tmp_path, algorithm, loss_key):
    exp = experiment(uav_task(), algorithm, HgatConfig.for_task(uav_task(), hidden=16, heads=2), tmp_path,
                     loggers=["csv"])
    assert exp.model_config.is_rnn
    exp.run()
    logged = scalars(exp)
    assert len(logged[loss_key]) == 2 and all(map(torch.isfinite, torch.tensor(logged[loss_key])))
    for m in ("coverage", "fairness", "energy"):  # the env's metrics, running (info) and per finished episode
        assert len(logged[f"collection_info_{m}"]) == 2
        assert len(logged[f"collection_episode_{m}"]) >= 1
    assert 0.0 <= logged["collection_episode_coverage"][-1] <= 1.0


@pytest.mark.parametrize("algorithm, loss_key", [(MappoConfig, "train_agent_loss_objective"), (IqlConfig, "train_agent_loss")])
def test_experiment_with_hgat_on_a_vmas_task(tmp_path, algorithm, loss_key):
    """VMAS discovery through ``VmasEntityTask`` (3 agents, 3 targets): HGAT reads its entity layout, and the
    scenario's metric reaches the logger."""
    pytest.importorskip("vmas")
    task = VmasEntityTask.DISCOVERY.get_task()
    task.config.update({"n_agents": 3, "n_targets": 3, "max_steps": 10})
    exp = experiment(task, algorithm, HgatConfig.for_task(task, hidden=16, heads=2), tmp_path, loggers=["csv"])
    exp.run()
    logged = scalars(exp)
    assert len(logged[loss_key]) == 2 and all(map(torch.isfinite, torch.tensor(logged[loss_key])))
    assert len(logged["collection_info_covered"]) == 2


@pytest.mark.parametrize("algorithm", [IppoConfig, QmixConfig, MasacConfig])
def test_ippo_qmix_and_masac_train_hgat_on_uav_recon(tmp_path, algorithm):
    exp = experiment(uav_task(), algorithm, HgatConfig.for_task(uav_task(), hidden=16, heads=2), tmp_path,
                     loggers=["csv"])
    exp.run()
    losses = {k: v for k, v in scalars(exp).items() if k.startswith("train_uav_loss")}
    assert losses and all(len(v) == 2 and all(map(torch.isfinite, torch.tensor(v))) for v in losses.values()), losses


def test_predator_prey_both_groups_train(tmp_path):
    task = TorchrlHgatTask.PREDATOR_PREY.get_task()
    task.config.update({"n_predators": 2, "n_prey": 2, "episode_length": 10})
    exp = experiment(task, MappoConfig, HgatConfig.for_task(task, hidden=16, heads=2, gru=False), tmp_path,
                     iters=1, loggers=["csv"])
    exp.run()
    logged = scalars(exp)
    assert {"train_predator_loss_objective", "train_prey_loss_objective", "collection_info_score"} <= set(logged)


def test_policy_trained_at_5_evaluates_at_10(tmp_path):
    small = experiment(uav_task(n_uavs=5), IqlConfig, HgatConfig.for_task(uav_task(), hidden=16, heads=2),
                       tmp_path / "n5", iters=1)
    small.run()
    large = experiment(uav_task(n_uavs=10), IqlConfig, HgatConfig.for_task(uav_task(), hidden=16, heads=2),
                       tmp_path / "n10", iters=1)
    large.policy.load_state_dict(small.policy.state_dict())  # every parameter: HGAT is size-free
    with torch.no_grad():
        rollout = large.test_env.rollout(10, policy=large.policy, break_when_any_done=False)
    assert rollout["uav", "action"].shape == (2, 10, 10)
    assert rollout["uav", "action_value"].isfinite().all()
    assert rollout["next", "info", "coverage"].isfinite().all()


@pytest.mark.parametrize("frame", ["egocentric", "absolute"])
def test_checkpoint_weights_load_and_act_alike(tmp_path, frame):
    """An hgat_vb Q-network's weights load into the IQL policy's Hgat of the same frame, which then gives the same
    Q-values (the egocentric one on the task's scaled states undone to the env's units)."""
    task = uav_task()
    exp = experiment(task, IqlConfig, HgatConfig.for_task(task, hidden=16, heads=2, frame=frame), tmp_path, iters=1)
    base = task.get_env_fun(2, False, 0, "cpu")()
    qnet = HGATQNet.from_env(base, group="uav", normalize_states=True, hidden=16, heads=2, frame=frame)
    report = load_hgat_weights(exp.policy, {"networks": {"uav": qnet.state_dict()}})
    assert report["skipped"] == [] and len(report["loaded"]) == len(qnet.state_dict())
    td = exp.test_env.reset()
    ours = qnet(td.clone())["uav", "action_value"]
    theirs = exp.policy(td.clone())["uav", "action_value"]
    assert torch.allclose(ours, theirs, atol=1e-5)


def test_gru_unroll_over_a_sequence_matches_the_steps(tmp_path):
    """The losses' path (``[sequences, time]``, unrolled from zeros) gives the Q-values collection computed step by
    step from the primed hidden state."""
    task = uav_task()
    exp = experiment(task, IqlConfig, HgatConfig.for_task(task, hidden=16, heads=2), tmp_path, iters=1)
    with torch.no_grad():
        rollout = exp.test_env.rollout(6, policy=exp.policy, break_when_any_done=False)  # [2 worlds, 6 steps]
        stepped = rollout["uav", "action_value"].clone()
        unrolled = exp.policy(rollout.exclude(("uav", "action_value")))["uav", "action_value"]
    assert rollout["uav", "_hidden_hgat_0"][:, 1:].abs().sum() > 0  # the steps carried a state
    assert torch.allclose(unrolled, stepped, atol=1e-5)


@pytest.mark.parametrize("algorithm", [IqlConfig, MappoConfig])
def test_dropping_unobserved_entities_outside_vmap_changes_no_output(tmp_path, algorithm):
    """Outside torch.vmap Hgat drops the PoIs nobody observes; under it (torchrl's GAE) it keeps them all: both give
    the same outputs and the same gradients."""
    task = uav_task(n_pois=12)
    exp = experiment(task, algorithm, HgatConfig.for_task(task, hidden=16, heads=2, gru=False), tmp_path, iters=1)
    td = exp.test_env.rollout(4, break_when_any_done=False).flatten(0, 1)  # [8 states]
    assert not td["uav", "obs_mask", "poi"].any(-2).all()  # some PoI is observed by no UAV of its world
    models = [m for m in exp.policy.modules() if isinstance(m, Hgat)]
    if algorithm is MappoConfig:
        models += [m for m in exp.losses["uav"].critic_network.modules() if isinstance(m, Hgat)]
    for model in models:
        out_key = model.out_key
        direct = model(td.clone())[out_key]
        vmapped = torch.vmap(model, (0,))(torch.stack([td, td]).clone())[out_key]
        assert torch.allclose(vmapped[0], direct, atol=1e-5) and torch.allclose(vmapped[1], direct, atol=1e-5)
        grads = []
        for run in (lambda t: model(t)[out_key], lambda t: torch.vmap(model, (0,))(t.unsqueeze(0))[out_key][0]):
            model.zero_grad()
            run(td.clone()).square().sum().backward()
            grads.append([p.grad.clone() for p in model.parameters() if p.grad is not None])
        assert len(grads[0]) == len(grads[1]) > 0
        for a, b in zip(*grads):
            assert torch.allclose(a, b, atol=1e-5)


@pytest.mark.parametrize("frame", ["egocentric", "absolute"])
def test_egocentric_hgat_is_unchanged_by_translating_the_world(tmp_path, frame):
    """``HgatConfig(frame="egocentric")`` reads positions only relative to the agent (and its border distances,
    clamped at the sensing range): moving every entity of a world by the same offset, far from the walls, leaves its
    outputs unchanged; the absolute frame's change."""
    task = uav_task()
    config = HgatConfig.for_task(task, hidden=16, heads=2, gru=False, frame=frame)
    exp = experiment(task, IqlConfig, config, tmp_path, iters=1)
    model = next(m for m in exp.policy.modules() if isinstance(m, Hgat))
    td = exp.test_env.rollout(3, break_when_any_done=False).flatten(0, 1)  # [6 states]
    scale = dict(config.state_scale)
    (x0, y0), (sx, sy) = scale["uav"][0][:2], scale["uav"][1][:2]
    margin = config.sensing_range + 10.0  # beyond the clamp of the border features, and beyond the shift

    def at(offset):
        out = td.clone()
        for g in ("uav", "poi"):
            loc, s = (torch.tensor(v) for v in scale[g])
            raw = out["entities", g] * s + loc
            pos = torch.rand(*raw.shape[:-1], 2, generator=torch.Generator().manual_seed(1))
            raw[..., 0] = x0 - sx + margin + pos[..., 0] * (2 * sx - 2 * margin) + offset[0]
            raw[..., 1] = y0 - sy + margin + pos[..., 1] * (2 * sy - 2 * margin) + offset[1]
            out["entities", g] = (raw - loc) / s
        return model(out)[model.out_key]

    assert 2 * margin < min(2 * sx, 2 * sy)
    base, moved = at((0.0, 0.0)), at((7.0, -5.0))
    if frame == "egocentric":
        torch.testing.assert_close(moved, base, atol=1e-5, rtol=0)
    else:
        assert (moved - base).abs().max() > 1e-3


@pytest.mark.parametrize("algorithm, gru", [(MappoConfig, False), (IqlConfig, True)])
def test_sparse_and_dense_attention_give_the_same_outputs_and_gradients(tmp_path, algorithm, gru):
    """``HgatConfig(attention="sparse")`` (neighbour lists from the masks) and ``"dense"`` (masked attention) give
    the same outputs and gradients, for one batch dim (collection) and for ``[sequences, time]`` (the GRU's unroll)."""
    task = uav_task(n_pois=12)
    exp = experiment(task, algorithm, HgatConfig.for_task(task, hidden=16, heads=2, gru=gru), tmp_path, iters=1)
    with torch.no_grad():
        rollout = exp.test_env.rollout(4, policy=exp.policy, break_when_any_done=False)  # [2 worlds, 4 steps]
    models = [m for m in exp.policy.modules() if isinstance(m, Hgat)]
    if algorithm is MappoConfig:
        models += [m for m in exp.losses["uav"].critic_network.modules() if isinstance(m, Hgat)]
    for model in models:
        assert model.sparse  # the default
        for td in (rollout.flatten(0, 1), rollout):  # [8 states], [2 sequences, 4 steps]
            results = []
            for sparse in (True, False):
                model.sparse = sparse
                model.zero_grad()
                out = model(td.clone())[model.out_key]
                out.square().sum().backward()
                results.append((out.detach(), [p.grad.clone() for p in model.parameters() if p.grad is not None]))
            model.sparse = True
            (out_s, grad_s), (out_d, grad_d) = results
            torch.testing.assert_close(out_s, out_d, atol=1e-5, rtol=0)
            assert len(grad_s) == len(grad_d) > 0
            for a, b in zip(grad_s, grad_d):
                torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
