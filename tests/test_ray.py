"""Collection on Ray workers (collector.backend=ray): a local Ray instance of 2 workers feeds HGAT-VB's training.

One Ray instance of the 2 CPUs the tests need serves the module (started once: its start-up is most of these
tests' time); where it does not start, or its first task does not run within ``RAY_START_TIMEOUT_S`` (conftest.py), the
tests are skipped with the reason. ``train`` uses an instance that is already running and leaves it running.
"""
import os
import signal
import sys

import pytest
import torch
from tensordict import TensorDict
from torchrl.modules import EGreedyModule

from torchrl_hgat import train as train_module
from torchrl_hgat.checkpoint import load_checkpoint
from torchrl_hgat.config import Config, ConfigError, from_dict, parse_overrides, to_dict
from torchrl_hgat.train import resume_config, train


TINY = ["env.num_envs=8", "env.n_uavs=3", "env.n_pois=10", "env.area_size=60", "env.episode_length=20",
        "model.hidden=32", "model.dtype=fp32", "training.frames_per_batch=160", "training.batch_size=64",
        "training.warmup_frames=160", "training.updates_per_batch=2", "training.total_frames=640",
        "training.progress=false", "training.checkpoint_every=0", "training.eval_episodes=0", "training.logger=none",
        "algo.eps_hold_frames=0", "algo.eps_decay_frames=640", "algo.eps_end=0.1"]
RAY = ["collector.backend=ray", "collector.num_workers=2"]


def tiny(tmp_path, *extra):
    return parse_overrides(TINY + [f"training.out_dir={tmp_path}", *extra])


def weights(policy) -> TensorDict:
    return TensorDict.from_module(policy).data.clone()


def epsilons(policy) -> list[float]:
    return [m.eps.item() for m in policy.modules() if isinstance(m, EGreedyModule)]


@pytest.mark.slow
@pytest.mark.timeout(900)  # a hang guard: the workers start in ~10 s idle, several times that on a loaded machine
def test_two_workers_fill_the_buffer_and_act_with_the_latest_weights(tmp_path, monkeypatch, ray_instance):
    seen = {"batches": [], "syncs": [], "buffers": [], "env_fn": None, "seed": None}
    make_collector = train_module.make_collector

    def spy_collector(cfg, env_fn, policy, total_frames, seed):
        collector, shutdown = make_collector(cfg, env_fn, policy, total_frames, seed)
        seen["env_fn"], seen["seed"] = env_fn, seed
        sync = collector.update_policy_weights_

        def checked_sync(*args, **kwargs):  # after each sync: what every worker holds, next to the driver's policy
            sync(*args, **kwargs)
            remote = collector.get_distant_attr("policy")
            seen["syncs"].append((weights(policy), epsilons(policy), [weights(p) for p in remote],
                                  [epsilons(p) for p in remote]))

        collector.update_policy_weights_ = checked_sync
        return collector, shutdown

    episode_stats = train_module.episode_stats

    def spy_stats(data, groups):
        seen["batches"].append(data.select(("poi", "state")).clone())
        return episode_stats(data, groups)

    monkeypatch.setattr(train_module, "make_collector", spy_collector)
    monkeypatch.setattr(train_module, "episode_stats", spy_stats)
    cfg = tiny(tmp_path, *RAY)
    algorithm_class = type(train_module.get_algorithm(cfg))
    replay_buffer = algorithm_class.replay_buffer
    monkeypatch.setattr(algorithm_class, "replay_buffer",
                        lambda self: seen["buffers"].append(replay_buffer(self)) or seen["buffers"][-1])
    summary = train(cfg)

    assert ray_instance.is_initialized()  # train leaves an instance it did not start running
    assert summary["counters"]["frames"] == 640 and summary["counters"]["updates"] == 8
    # each batch: [env.num_envs worlds, 20 steps], worker i's 4 worlds (seeded seed + i * 2**20) in rows 4i..4i+3
    assert [b.shape for b in seen["batches"]] == [torch.Size([8, 20])] * 4
    first = seen["batches"][0]
    for i in range(2):
        reset = seen["env_fn"](num_envs=4, seed=seen["seed"] + (i << 20)).reset()
        assert torch.equal(first["poi", "state"][4 * i:4 * i + 4, 0], reset["poi", "state"])
    # every frame of both workers reached the buffer, in collection order
    (buffer,) = seen["buffers"]
    assert len(buffer) == 640
    stored = buffer[:]["poi", "state"].reshape(4, 8, 20, *first["poi", "state"].shape[2:])
    assert torch.equal(stored, torch.stack([b["poi", "state"] for b in seen["batches"]]))
    # weights sent before each batch: the workers hold exactly the driver's parameters and epsilon each time,
    # and these change between batches (the updates and the schedule)
    assert len(seen["syncs"]) == 4
    for driver, driver_eps, remote, remote_eps in seen["syncs"]:
        assert len(remote) == 2
        for w, eps in zip(remote, remote_eps):
            assert (w == driver).all() and eps == driver_eps
    drivers = [s[0] for s in seen["syncs"]]
    assert all(not (a == b).all() for a, b in zip(drivers, drivers[1:]))
    assert [s[1] for s in seen["syncs"]] == [[pytest.approx(0.9 - 0.8 * f / 640)] for f in (0, 160, 320, 480)]


@pytest.mark.slow
@pytest.mark.timeout(900)  # a hang guard: the workers start in ~10 s idle, several times that on a loaded machine
def test_sigterm_stops_with_a_checkpoint_then_resumes_locally(tmp_path, monkeypatch, ray_instance):
    update, calls = train_module.update, []

    def update_then_sigterm(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGTERM)
        return update(*args, **kwargs)

    monkeypatch.setattr(train_module, "update", update_then_sigterm)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(tmp_path, *RAY))
    assert ray_instance.is_initialized()
    state = load_checkpoint(tmp_path / "checkpoint.pt")
    # the second batch was cut short at its first update: the checkpoint is the first batch's, which resuming redoes
    assert state["counters"]["frames"] == 160 and state["counters"]["updates"] == 2
    assert state["config"]["collector"]["backend"] == "ray"
    monkeypatch.setattr(train_module, "update", update)
    base = resume_config(tmp_path / "checkpoint.pt")
    assert base.collector.backend == "ray" and base.collector.num_workers == 2
    resumed = train(parse_overrides([f"training.resume={tmp_path / 'checkpoint.pt'}", "collector.backend=local"],
                                    base=base))
    assert resumed["counters"]["frames"] == 640 and resumed["config"]["collector"]["backend"] == "local"


def test_bad_collector_settings_are_refused_with_the_key(tmp_path):
    with pytest.raises(ConfigError, match=r"collector.backend must be one of \('local', 'ray'\), got 'bogus'"):
        parse_overrides(["collector.backend=bogus"])
    with pytest.raises(ConfigError, match="collector.num_workers must be >= 1, got 0"):
        parse_overrides(["collector.num_workers=0"])
    with pytest.raises(ConfigError, match="unknown config key 'collector.workers'"):
        parse_overrides(["collector.workers=2"])
    with pytest.raises(ConfigError, match=r"env.num_envs \(8\) must be a multiple of collector.num_workers \(3\)"):
        train(tiny(tmp_path, "collector.backend=ray", "collector.num_workers=3"))


def test_ray_backend_without_ray_says_how_to_install_it(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(ConfigError, match=r'collector.backend=ray needs ray.*pip install -e "\.\[ray\]"'):
        train(tiny(tmp_path, *RAY))
    assert not (tmp_path / "history.jsonl").exists()  # refused before anything ran


def test_the_collector_section_round_trips_and_old_configs_get_its_defaults():
    cfg = parse_overrides(RAY + ["collector.ray_address=head:6379", "collector.worker_threads=4"])
    assert from_dict(to_dict(cfg)) == cfg
    old = to_dict(Config())
    del old["collector"]  # a checkpoint written before the collector section existed
    assert from_dict(old).collector == Config().collector
