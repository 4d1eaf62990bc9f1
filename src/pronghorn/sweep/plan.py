"""What a sweep runs: seeds, a grid and random draws of scenario parameters, checked before it starts.

A sweep is a list of ``Run``: one scenario, its robot, a set of ``--set`` overrides and a seed.
The runs are the grid's points (the product of every ``--grid KEY=v1,v2,…``) times ``--samples``
draws of the ``--random`` parameters times the seeds. A random parameter is drawn per run, from a
generator seeded by the sweep's ``sample_seed``, the run's seed, its sample index and the key, so
a run's parameters do not depend on which other runs the sweep holds, nor on the other keys or
their order (a resumed or widened sweep draws the same values). A run's id is a hash of
everything that defines it: a rerun with the same output folder finds the runs it already has
by their ids.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import zlib
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "Distribution",
    "Run",
    "SweepError",
    "SweepPlan",
    "parse_distribution",
    "parse_grid",
    "parse_seeds",
]


class SweepError(ValueError):
    """A sweep that cannot start: one line saying why."""


@dataclass(frozen=True)
class Distribution:
    """``uniform(a, b)``, ``randint(a, b)`` (both ends included) or ``choice(v1, v2, …)``."""

    kind: str
    args: tuple

    def draw(self, rng: np.random.Generator) -> str:
        """One value, as the text ``--set`` takes."""
        if self.kind == "uniform":
            return repr(float(rng.uniform(self.args[0], self.args[1])))
        if self.kind == "randint":
            return str(int(rng.integers(self.args[0], self.args[1], endpoint=True)))
        return str(self.args[int(rng.integers(len(self.args)))])

    def bounds(self) -> list[str]:
        """The values that span it (each is checked against the scenario's parameter before a run)."""
        if self.kind == "choice":
            return [str(a) for a in self.args]
        return [repr(a) if self.kind == "uniform" else str(a) for a in self.args]

    def __str__(self) -> str:
        return f"{self.kind}({', '.join(str(a) for a in self.args)})"


_DIST = re.compile(r"^\s*(uniform|randint|choice)\s*\((.*)\)\s*$")


def parse_distribution(key: str, text: str) -> Distribution:
    """``uniform(a,b)`` | ``randint(a,b)`` | ``choice(v1,…)``; SweepError naming the key otherwise."""
    m = _DIST.match(text)
    if not m:
        raise SweepError(f"--random {key}: '{text}' is not uniform(a,b), randint(a,b) or choice(v1,...)")
    kind, inner = m.group(1), [a.strip() for a in m.group(2).split(",")]
    if any(not a for a in inner):
        raise SweepError(f"--random {key}: an empty value in '{text}'")
    if kind == "choice":
        return Distribution(kind, tuple(inner))
    if len(inner) != 2:
        raise SweepError(f"--random {key}: {kind} takes two bounds, got {len(inner)} in '{text}'")
    try:
        lo, hi = (float(a) if kind == "uniform" else int(a) for a in inner)
    except ValueError:
        raise SweepError(f"--random {key}: the bounds of '{text}' are not numbers") from None
    if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
        raise SweepError(f"--random {key}: '{text}' needs finite bounds with a <= b")
    return Distribution(kind, (lo, hi))


def parse_seeds(text: str) -> list[int]:
    """``0-99``, ``0,3,7`` or a mix (``0-4,10``): distinct non-negative seeds, in order."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise SweepError(f"--seeds: '{part}' is not a seed or a range A-B (in '{text}')")
        a = int(m.group(1))
        b = int(m.group(2)) if m.group(2) is not None else a
        if b < a:
            raise SweepError(f"--seeds: the range '{part}' runs backwards")
        seeds.extend(s for s in range(a, b + 1) if s not in seeds)
    if len(seeds) > 100_000:
        raise SweepError(f"--seeds: {len(seeds)} seeds (at most 100000)")
    return seeds


def parse_grid(items: list[str]) -> dict[str, list[str]]:
    """``KEY=v1,v2,…`` items into {key: values}; an empty or repeated key is refused."""
    grid: dict[str, list[str]] = {}
    for item in items:
        key, values = _key_value("--grid", item)
        vals = [v.strip() for v in values.split(",")]
        if not values.strip() or any(not v for v in vals):
            raise SweepError(f"--grid {key}: an empty value in '{item}' (an empty grid runs nothing)")
        if key in grid:
            raise SweepError(f"--grid {key}: given twice")
        grid[key] = vals
    return grid


def parse_random(items: list[str]) -> dict[str, Distribution]:
    """``KEY=dist(…)`` items into {key: Distribution}."""
    out: dict[str, Distribution] = {}
    for item in items:
        key, text = _key_value("--random", item)
        if key in out:
            raise SweepError(f"--random {key}: given twice")
        out[key] = parse_distribution(key, text)
    return out


def _key_value(flag: str, item: str) -> tuple[str, str]:
    if "=" not in item:
        raise SweepError(f"{flag} expects KEY=..., got '{item}'")
    key, value = item.split("=", 1)
    key = key.strip()
    if not key:
        raise SweepError(f"{flag}: no key in '{item}'")
    return key, value


@dataclass(frozen=True)
class Run:
    """One run of a sweep: what ``pronghorn run SCENARIO --robot R --set … --seed S`` does."""

    scenario: str
    robot: str
    seed: int
    overrides: tuple[tuple[str, str], ...]  # fixed, grid and drawn, in that order
    variant: str  # the grid point, "KEY=v KEY=v" ("" without a grid)
    sample: int = 0
    duration: float | None = None
    control_rate: float = 400.0

    @property
    def run_id(self) -> str:
        """A hash of everything that defines the run (its row's key in the table)."""
        text = json.dumps(
            [self.scenario, self.robot, self.seed, sorted(self.overrides), self.duration, self.control_rate]
        )
        return hashlib.sha1(text.encode()).hexdigest()[:12]

    def params(self) -> dict[str, str]:
        """The overrides as {key: value} (a later one wins, as with repeated ``--set``)."""
        return dict(self.overrides)


@dataclass
class SweepPlan:
    """The sweep's definition; ``runs()`` lists its runs, ``validate()`` checks them first."""

    scenario: str
    robot: str
    seeds: list[int]
    fixed: list[tuple[str, str]] = field(default_factory=list)
    grid: dict[str, list[str]] = field(default_factory=dict)
    random: dict[str, Distribution] = field(default_factory=dict)
    samples: int = 1
    sample_seed: int = 0
    duration: float | None = None
    control_rate: float = 400.0

    def runs(self) -> list[Run]:
        """Every run: grid points × samples × seeds."""
        keys = list(self.grid)
        points = list(itertools.product(*(self.grid[k] for k in keys))) if keys else [()]
        out = []
        for point in points:
            grid_set = tuple(zip(keys, point, strict=True))
            variant = " ".join(f"{k}={v}" for k, v in grid_set)
            for sample in range(self.samples):
                for seed in self.seeds:
                    drawn = self._draw(seed, sample)
                    overrides = (*self.fixed, *grid_set, *drawn)
                    out.append(
                        Run(
                            self.scenario,
                            self.robot,
                            seed,
                            tuple(overrides),
                            variant,
                            sample,
                            self.duration,
                            self.control_rate,
                        )
                    )
        return out

    def _draw(self, seed: int, sample: int) -> tuple[tuple[str, str], ...]:
        if not self.random:
            return ()
        # one generator per key: a key's values do not depend on the other keys or their order
        return tuple(
            (k, d.draw(np.random.default_rng([self.sample_seed, seed, sample, zlib.crc32(k.encode())])))
            for k, d in self.random.items()
        )

    def validate(self) -> None:
        """SweepError (one line) for anything a run would refuse, before any run starts."""
        from pronghorn.model import load_robot
        from pronghorn.runner import build_params
        from pronghorn.scenarios import get_scenario

        if not self.seeds:
            raise SweepError("--seeds: no seeds")
        if not (1 <= self.samples <= 100_000):
            raise SweepError(f"--samples must be in [1, 100000], got {self.samples}")
        if self.samples > 1 and not self.random:
            raise SweepError("--samples needs --random parameters to draw")
        both = set(self.grid) & set(self.random)
        if both:
            raise SweepError(f"{sorted(both)[0]}: both in --grid and --random")
        if self.duration is not None and not (0.0 < self.duration <= 3600.0):
            raise SweepError("--duration must be in (0, 3600] s")
        if not (10.0 <= self.control_rate <= 4000.0):
            raise SweepError("--control-rate must be in [10, 4000] Hz")
        try:
            scenario = get_scenario(self.scenario)
        except (KeyError, ValueError) as err:
            raise SweepError(_message(err)) from None
        try:
            robot = load_robot(self.robot)
        except Exception as err:  # noqa: BLE001 - any refusal of the robot file, in one line
            raise SweepError(f"--robot {self.robot}: {_message(err)}") from None
        # every value each key can take, one key at a time on the scenario's defaults (a run
        # would refuse the same value the same way)
        singles = [*self.fixed]
        singles += [(k, v) for k, vals in self.grid.items() for v in vals]
        singles += [(k, v) for k, d in self.random.items() for v in d.bounds()]
        for key, value in singles:
            try:
                build_params(scenario, [(key, value)], robot)
            except (KeyError, ValueError) as err:
                raise SweepError(_message(err)) from None


def _message(err: BaseException) -> str:
    return str(err.args[0]) if err.args else str(err)
