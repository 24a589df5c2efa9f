"""`CorridorVectorEnv`: N robots, each in its own world, stepped in one process: the
N-robot view of the simulation core (`corridor_env.core`).

Made by ``gymnasium.make_vec("corridor_env/Corridor-v0", num_envs=N)`` (the registration's
``vector_entry_point``). The sub-environments are independent copies, as Gymnasium's
`VectorEnv` defines them: each has its own generator, layout, people, start, goal, wheel
errors, odometry and laser offsets; they share at most their static walls (one grid for a
scenario without random obstacles). Sub-env k after ``reset(seed=s)`` is `CorridorEnv`
after ``reset(seed=s + k)``, bit for bit, step for step (tested). A step is, per block of
64 sub-envs, one call of the noise kernel and one of the step kernel (`corridor_env.tick`:
motion, odometry, every scan) per static grid.

Autoreset follows Gymnasium's ``AutoresetMode.NEXT_STEP``: the step after a sub-env
terminates or truncates resets it (its generator continues, as `CorridorEnv.reset()`
without a seed), ignores its action and returns its first observation and info with
reward 0. ``max_episode_steps`` (from the registration: 1000) truncates, as the
``TimeLimit`` wrapper does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from corridor_env.config import OdometryConfig, RewardConfig, RobotConfig, build
from corridor_env.core import Core
from corridor_env.env import RESET_OPTIONS, check_dt, make_lasers, reset_pose, single_spaces
from corridor_env.geometry import Pose2D
from corridor_env.lms200_model import LMS200Config, SimulatedLMS200
from corridor_env.scenarios import Scenario, load
from corridor_env.world import World

__all__ = ["CorridorVectorEnv"]


class CorridorVectorEnv(VectorEnv):
    """``num_envs`` independent corridor robots (see the module docstring).

    Spaces, reward and termination are those of `CorridorEnv`, batched. ``info`` holds
    arrays: ``pose`` (N, 3) true world poses, ``odom_pose`` (N, 3) odometry-frame poses,
    ``start_pose`` (N, 3), ``scan`` (N, B) REP-117 ranges [m] of the first laser
    (``scan_1``, ... the others), ``collision``, ``goal_reached`` (N,) bool,
    ``distance_to_goal`` [m], ``sim_time`` [s], ``certified``, ``redraws`` (N,), each with
    its ``_key`` mask.

    ``reset(seed=, options=)``: ``seed`` an int (sub-env k gets ``seed + k``), a list of N
    seeds or None; options ``scenario``, ``start``, ``goal`` as in `CorridorEnv`, either one
    value for every sub-env or a sequence of N (None entries: drawn), and ``reset_mask``
    (N,) bool to reset only some sub-envs (the others keep their state and observation).

    Constructor: as `CorridorEnv` (``laser``: None or simulated LMS 200s only, one set for
    every sub-env), plus ``num_envs``, ``max_episode_steps`` and ``render_mode``
    (``"rgb_array"`` or ``"human"``; `render` draws one sub-env or a grid of them).
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10,
                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 8,
        scenario: str | Path | Scenario = "straight",
        laser: Any = None,
        *,
        laser_config: LMS200Config | Mapping[str, Any] | None = None,
        robot_config: RobotConfig | Mapping[str, Any] | None = None,
        odometry_config: OdometryConfig | Mapping[str, Any] | None = None,
        reward_config: RewardConfig | Mapping[str, Any] | None = None,
        dt: float = 0.1,
        max_episode_steps: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, "
                             f"got {render_mode!r}")
        if max_episode_steps is not None and (not isinstance(max_episode_steps, int)
                                              or max_episode_steps < 1):
            raise ValueError(f"max_episode_steps must be a positive integer or None, "
                             f"got {max_episode_steps!r}")
        self.num_envs = num_envs
        self.render_mode = render_mode
        self.dt = check_dt(dt)
        self.max_episode_steps = max_episode_steps
        self.scenario = load(scenario)
        self.robot_config = build(RobotConfig, robot_config)
        self.odometry_config = build(OdometryConfig, odometry_config)
        self.reward_config = build(RewardConfig, reward_config)
        self.laser_config = build(LMS200Config, laser_config)
        specs = laser if isinstance(laser, Sequence) and not isinstance(laser, str) else [laser]
        for spec in specs:  # checked before anything opens a device
            if spec is not None and not isinstance(spec, SimulatedLMS200):
                raise ValueError(f"the vector env simulates its lasers; {spec!r} serves one "
                                 "robot: use CorridorEnv for it")
        self.lasers = make_lasers(laser, self.laser_config, self.scenario)
        self.laser = self.lasers[0]
        self.scan_geometry = self.laser.geometry
        self.single_action_space, self.single_observation_space = single_spaces(
            self.robot_config, self.lasers)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.core = Core(num_envs, self.lasers, self.robot_config, self.odometry_config,
                         self.reward_config, self.dt)
        self._steps = np.zeros(num_envs, dtype=np.int64)
        self._pending = np.zeros(num_envs, dtype=bool)
        self._mask_keys: tuple[str, ...] | None = None  # info's "_key" masks (same keys always)
        self._renderer = None

    @property
    def worlds(self) -> list[World | None]:
        """Each sub-env's world of its current episode."""
        return self.core.worlds

    # -- gymnasium API ------------------------------------------------------------------
    def reset(self, *, seed: int | Sequence[int] | None = None,
              options: dict[str, Any] | None = None):
        n = self.num_envs
        if seed is None or isinstance(seed, int | np.integer):
            seeds = [None if seed is None else int(seed) + k for k in range(n)]
        else:
            seeds = list(seed)
            if len(seeds) != n:
                raise ValueError(f"reset seed list must have {n} entries, got {len(seeds)}")
        super().reset(seed=seeds[0])
        options = dict(options or {})
        unknown = sorted(set(options) - set(RESET_OPTIONS) - {"reset_mask"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; valid: "
                             f"{[*RESET_OPTIONS, 'reset_mask']}")
        mask = np.ones(n, dtype=bool)
        if "reset_mask" in options:
            mask = np.asarray(options["reset_mask"], dtype=bool)
            if mask.shape != (n,):
                raise ValueError(f"reset option 'reset_mask' must have shape ({n},), got {mask.shape}")
        scenario = _per_env(options.get("scenario"), n, "scenario",
                            lambda v: isinstance(v, str | Path | Scenario))
        start = _per_env(options.get("start"), n, "start",
                         lambda v: isinstance(v, Pose2D) or _numbers(v, 3))
        goal = _per_env(options.get("goal"), n, "goal", lambda v: _numbers(v, 2))
        core = self.core
        rows = np.flatnonzero(mask)
        if any(w is None for k, w in enumerate(core.worlds) if not mask[k]):
            raise ValueError("reset_mask leaves sub-envs that were never reset; reset them all first")
        for k in rows:
            if seeds[k] is not None or core.rngs[k] is None:
                core.rngs[k], _ = seeding.np_random(seeds[k])
            if scenario[k] is not None:
                core.scenarios[k] = load(scenario[k])
            pose = None if start[k] is None else reset_pose(start[k], "start")
            core.reset_robot(k, core.scenarios[k] or self.scenario, pose, goal[k])
        self._steps[rows] = 0
        self._pending[rows] = False
        core.outputs()
        for lo in range(0, n, core.block):
            hi = min(lo + core.block, n)
            mine = rows[(rows >= lo) & (rows < hi)]
            core.draw(mine, np.zeros(mine.size, dtype=bool), lo)
            core.tick(core.everyone[lo:hi], np.zeros(hi - lo, dtype=bool), np.zeros((hi - lo, 2)),
                      lo)
        obs, info, _ = core.views()
        return obs, self._info(info)

    def _check_actions(self, actions: Any) -> np.ndarray:
        try:
            a = np.asarray(actions, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"actions must be ({self.num_envs}, 2) wheel speeds [m/s]") from None
        if a.shape != (self.num_envs, 2):
            raise ValueError(f"actions must have shape ({self.num_envs}, 2), got {a.shape}")
        # a finite sum is the quick test (measured: 6 -> 1.4 us for 64 robots); a sum of
        # finite numbers may overflow, so only the element test names the bad ones
        if not math.isfinite(a.sum()) and not np.isfinite(a).all():
            bad = sorted({int(i) for i in np.argwhere(~np.isfinite(a))[:, 0]})
            raise ValueError(f"actions must be finite wheel speeds [m/s]; sub-env(s) {bad} are not")
        return a

    def step(self, actions: Any):
        core = self.core
        if core.worlds[0] is None:
            raise RuntimeError("call reset() before step()")
        a = self._check_actions(actions)
        restarting = np.flatnonzero(self._pending)
        for k in restarting.tolist():  # NEXT_STEP autoreset: the generator continues
            core.reset_robot(k, core.scenarios[k], None, None)
        moving = ~self._pending
        core.outputs()
        for lo in range(0, self.num_envs, core.block):  # block by block (`Core.block`)
            hi = min(lo + core.block, self.num_envs)
            block = moving[lo:hi]
            rows = core.everyone[lo:hi]
            core.draw(rows, block, lo)
            core.tick(rows, block, a[lo:hi], lo)
        obs, info, reward = core.views()
        self._steps += moving
        terminated = info["collision"] | info["goal_reached"]
        if self.max_episode_steps is not None:
            truncated = self._steps >= self.max_episode_steps
        else:
            truncated = np.zeros(self.num_envs, dtype=bool)
        if restarting.size:  # the first observation of a new episode
            self._steps[restarting] = 0
            reward[restarting] = 0.0
            terminated[restarting] = False
            truncated[restarting] = False
        self._pending = terminated | truncated
        return obs, reward, terminated, truncated, self._info(info)

    def _info(self, info: dict[str, Any]) -> dict[str, Any]:
        if self._mask_keys is None:
            self._mask_keys = tuple(f"_{key}" for key in info)
        info.update(dict.fromkeys(self._mask_keys, np.ones(self.num_envs, dtype=bool)))
        return info

    # -- rendering ----------------------------------------------------------------------
    def render(self, envs: int | Sequence[int] | None = None):
        """Sub-env ``envs`` (an index), or a grid of several (a sequence; None: all)."""
        if self.render_mode is None:
            raise ValueError("render() needs render_mode 'rgb_array' or 'human' at construction")
        if self.core.worlds[0] is None:
            raise RuntimeError("call reset() before render()")
        indices = range(self.num_envs) if envs is None else (
            [envs] if isinstance(envs, int | np.integer) else list(envs))
        bad = [k for k in indices if not 0 <= k < self.num_envs]
        if bad or not indices:
            raise ValueError(f"render envs must be indices in [0, {self.num_envs}), got {envs!r}")
        if self._renderer is None:
            from corridor_env.render import Renderer  # lazy: pygame is an optional extra

            self._renderer = Renderer(self.render_mode, self.metadata["render_fps"])
        if len(indices) == 1:
            return self._renderer.show(self._renderer.draw(self.core, int(indices[0])))
        return self._renderer.show(self._renderer.grid(self.core, [int(k) for k in indices]))

    def close_extras(self, **kwargs: Any) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        for las in self.lasers:
            las.close()


def _numbers(value: Any, size: int) -> bool:
    """True when ``value`` is a flat sequence of ``size`` numbers."""
    try:
        return np.asarray(value, dtype=np.float64).shape == (size,)
    except (TypeError, ValueError):
        return False


def _per_env(value: Any, n: int, what: str, is_single: Any) -> list[Any]:
    """One reset option's value per sub-env: a single value for all, or a sequence of N."""
    if value is None or is_single(value):
        return [value] * n
    if isinstance(value, Sequence | np.ndarray) and len(value) == n:
        return list(value)
    raise ValueError(f"reset option {what!r} must be one value or a sequence of {n} "
                     f"(one per sub-env), got {value!r}")

