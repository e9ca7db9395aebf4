"""Plans: named runs, each a list of ``torchrl-hgat train`` overrides and a seed, checked before anything runs."""
from __future__ import annotations

import itertools
import re
from dataclasses import dataclass
from pathlib import Path

from ..config import Config, ConfigError, parse_overrides

#: keys the launcher sets for every run (its seed, folder and one thread), so a plan may not set them
RESERVED = ("training.seed", "training.out_dir", "training.resume", "training.threads", "training.progress")


@dataclass(frozen=True)
class Run:
    """One training run: ``name`` (its folder ``<out>/runs/<name>/``), ``point`` (the name shared by the runs
    that differ only in their seed), ``overrides`` (``key=value`` items, without the seed) and ``seed``."""

    name: str
    point: str
    overrides: tuple[str, ...]
    seed: int

    def folder(self, out) -> Path:
        return Path(out) / "runs" / self.name

    def train_overrides(self, out) -> list[str]:
        """The overrides a launch trains with: the run's, then its seed, one thread, no progress bar, its folder
        (absolute, so that a resumed run writes where it was started from any working directory)."""
        return [*self.overrides, f"training.seed={self.seed}", "training.threads=1", "training.progress=false",
                f"training.out_dir={self.folder(out).resolve()}"]


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def point_name(overrides) -> str:
    """A folder-safe name of ``overrides``: ``["training.lr=1e-3", "model.hidden=64"]`` ->
    ``"training.lr-1e-3__model.hidden-64"`` (``"base"`` for none)."""
    return "__".join(_safe(o.replace("=", "-", 1)) for o in overrides) or "base"


def override_key(item: str) -> str:
    """The key of a ``key=value`` item: ``"training.lr=1e-3"`` -> ``"training.lr"``."""
    return item.partition("=")[0].strip()


def check_reserved(items, option: str) -> None:
    """Refuse ``items`` that set a :data:`RESERVED` key, in one :class:`ConfigError` line naming ``option``."""
    bad = [o for o in items if override_key(o) in RESERVED]
    if bad:
        raise ConfigError(f"{option} cannot set {bad}: the launcher sets {', '.join(RESERVED)} for every run")


def time_limit(seconds: float | None, items=()) -> list[str]:
    """The override of a budget of ``seconds`` training seconds, ``["training.time_limit_minutes=<seconds/60>"]``
    (none for None); a budget <= 0, or one beside ``items`` that set ``training.time_limit_minutes``, raises one
    :class:`ConfigError` line."""
    if seconds is None:
        return []
    if seconds <= 0:
        raise ConfigError(f"--seconds must be > 0, got {seconds}")
    if any(override_key(o) == "training.time_limit_minutes" for o in items):
        raise ConfigError("--seconds sets training.time_limit_minutes: give one of them")
    return [f"training.time_limit_minutes={seconds / 60!r}"]


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``["training.lr=1e-3,3e-4", "model.hidden=64,128"]`` -> ``{"training.lr": ["1e-3", "3e-4"], ...}``."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, sep, values = item.partition("=")
        key = key.strip()
        if not sep or not key or not values:
            raise ConfigError(f"--grid takes KEY=VALUE1,VALUE2,... items, got {item!r}")
        if key in grid:
            raise ConfigError(f"--grid names {key} twice")
        grid[key] = [v.strip() for v in values.split(",")]
        if len(set(grid[key])) < len(grid[key]):
            raise ConfigError(f"--grid {item}: a value is given twice")
    return grid


def sweep_plan(grid: list[str], sets: list[str], seeds: int, one_at_a_time: bool = False
               ) -> tuple[list[Run], dict[str, Config]]:
    """The runs of a sweep: every point of the Cartesian product of ``grid`` (``KEY=V1,V2,...`` items) after
    the ``sets`` overrides, each at seeds ``0..seeds-1``; with the parsed config of each point. With
    ``one_at_a_time`` the points are the base (``sets`` alone, named ``base``) and one point per grid value,
    the other keys left at the base's values (a screen of many knobs at the cost of one run per value); there a
    ``sets`` item may set a grid key, the base's value of it.

    Everything is checked before it is returned: each ``--set`` item, each grid value (with the ``--set`` items),
    then each point's whole config, once (:func:`torchrl_hgat.train.check_config`). A failure raises one :class:`ConfigError`
    line naming the ``--set`` or ``--grid`` item, or the point.
    """
    from ..train import check_config

    if seeds < 1:
        raise ConfigError(f"--seeds must be >= 1, got {seeds}")
    check_reserved(sets, "--set")
    try:
        parse_overrides(sets)  # checks every value
    except ValueError as err:
        raise ConfigError(f"--set: {err}") from None
    values = parse_grid(grid)
    check_reserved(values, "--grid")
    both = [k for k in values if k in {override_key(o) for o in sets}]
    if both and not one_at_a_time:
        raise ConfigError(f"--grid and --set both set {both}")
    for key, options in values.items():
        for value in options:
            try:
                parse_overrides([*sets, f"{key}={value}"])
            except ValueError as err:
                raise ConfigError(f"--grid {key}={value}: {err}") from None
    if one_at_a_time:
        points = [[]] + [[f"{k}={v}"] for k, options in values.items() for v in options]
    else:
        points = [[f"{k}={v}" for k, v in zip(values, combo)] for combo in itertools.product(*values.values())]
    runs, configs = [], {}
    for point in points:
        name = point_name(point)
        if name in configs:
            raise ConfigError(f"--grid points {point} and another share the folder name {name!r}: use other values")
        try:
            items = [*sets, *point]
            config = parse_overrides(items)
            check_config(config)
            configs[name] = config
        except ValueError as err:
            raise ConfigError(f"--grid point {' '.join(point) or '(none)'}: {err}") from None
        runs += [Run(f"{name}__seed-{s}", name, tuple(items), s) for s in range(seeds)]
    return runs, configs


def metrics_of(cfg: Config) -> list[str]:
    """The episode metrics an evaluation of ``cfg``'s env reports (``("next", "metrics")`` entries)."""
    return list(cfg.env.make(num_envs=1).full_observation_spec["metrics"].keys())
