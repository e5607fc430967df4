"""The scenarios on highway-env (the reference backend): ``socialdrive/merge-v0``, ``socialdrive/exit-v0``.

``traffic.make_env(scenario, behavior, n_avs=4, n_hvs=18, seed=None, **config)`` builds one; the rules of
the road, the drivers, the AVs and the mission are in the ``traffic.scenarios`` docstring.

Differences from highway-env's single-agent envs, on purpose: rewards, terminations and infos are
kept per AV (``info["agents_rewards"]``, ``info["agents_terminated"]``), a crash ends the episode
only when it is the mission vehicle's or every AV has crashed, and a crashed vehicle brakes to a
stop and stays on the road. The observation is cheap (per-AV relative kinematics from numpy, not
highway-env's pandas ``Kinematics``). Infos hold plain values only (gymnasium's checker and vector
wrappers compare, copy and stack them); the full ``TrafficState`` (B = 1) is ``env.traffic_state()``.

>>> from socialdrive.traffic import make_env
>>> env = make_env("merge", "moderate", n_avs=1, n_hvs=3, seed=0, duration=2)
>>> obs, info = env.reset(seed=0)
>>> obs.shape  # (n_avs, N, features)
(1, 4, 7)
>>> obs, reward, terminated, truncated, info = env.step(None)  # AVs on autopilot
>>> env.traffic_state().time.tolist()
[1.0]
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from highway_env.envs.common.abstract import AbstractEnv

from ..atomic import atomic_write
from ..checks import check_int, check_keys
from ..kinds import scenario_type
from ..observation import REWARD_DEFAULTS, agent_rewards, agents_done, env_spaces, kinematics_observation, mean_reward
from ..option_checks import av_crash_ends, mission_crash_ends
from ..options import ScenarioOptions
from ..params import DriverParams
from ..recording import Recorder
from ..registration import register
from ..scenarios import resolve_seed
from ..starts import episode_start
from ..state import ACTIONS, TrafficState, episode_rng
from ..trajectory import Trajectory
from .road import build_road
from .vehicles import DriverVehicle, ScenarioAV

#: Rendering: the mission vehicle in orange (AVs green, HVs blue as in highway-env).
MISSION_COLOR = (255, 150, 30)


class ScenarioEnv(AbstractEnv):
    """A mixed-traffic scenario on highway-env: HVs with per-vehicle DriverParams, AVs with
    meta-actions, one mission vehicle. Subclasses set ``scenario``."""

    scenario: str = "merge"
    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 15}

    @classmethod
    def default_config(cls) -> dict:
        """``ScenarioOptions``' defaults (but ``scenario``: the class's), the run seed, the
        per-AV reward (``traffic.observation.REWARD_DEFAULTS``) and highway-env's render keys."""
        scenario = {k: v for k, v in ScenarioOptions().to_dict().items() if k != "scenario"}
        reward = {k: list(v) if isinstance(v, list) else v for k, v in REWARD_DEFAULTS.items()}
        return {
            **scenario,
            "seed": None,  # run seed used by reset() without a seed
            **reward,
            # rendering (highway-env)
            "screen_width": 1200,
            "screen_height": 160,
            "centering_position": [0.4, 0.5],
            "scaling": 3.0,
            "show_trajectories": False,
            "render_agent": True,
            "offscreen_rendering": None,
            "manual_control": False,
            "real_time_rendering": False,
        }

    def __init__(self, config: dict | None = None, render_mode: str | None = None):
        self.run_seed: int | None = None
        self.episode = -1
        self.vehicles: list = []
        self.mission_vehicle = None
        self._clear_outcome()
        self._frames: list | None = None
        self._frame_every = 1
        super().__init__(config=config, render_mode=render_mode)
        # highway-env's constructor already ran one reset; the user's first reset() without a seed
        # must still start episode 0 of the configured (or a fresh) run seed.
        self.run_seed, self.episode = None, -1

    # -- configuration ------------------------------------------------------------------------
    def configure(self, config: dict | None) -> None:
        config = dict(config or {})
        check_keys(f"{self.scenario} option", config, tuple(self.default_config()))
        super().configure(config)
        self._validate()

    def _validate(self) -> None:
        """The scenario options through ``ScenarioOptions`` (``self.options``); the config then
        holds their resolved values (the layout's duration and AV target speeds, the mission)."""
        c = self.config
        self.options = ScenarioOptions.from_dict(
            {"scenario": self.scenario, **{k: c[k] for k in ScenarioOptions.names() if k != "scenario"}}
        )
        o = self.options
        self.layout = o.road
        for k in (
            "n_avs",
            "n_hvs",
            "simulation_frequency",
            "policy_frequency",
            "urgent_merge_distance",
            "urgent_merge_braking",
        ):
            c[k] = getattr(o, k)
        c["speed_floor"] = o.resolved_speed_floor
        c["mission"] = o.resolved_mission
        c["duration"] = o.resolved_duration
        c["av_target_speeds"] = list(o.resolved_av_target_speeds)
        if c["seed"] is not None:
            resolve_seed(c["seed"])
        self.n_avs = c["n_avs"]
        self.n_hvs = o.max_hvs  # the vehicle columns; mixed traffic draws each episode's count below it
        self.n_vehicles = self.n_avs + self.n_hvs

    def define_spaces(self) -> None:
        self.action_type = None
        self.observation_type = None
        self.action_space, self.observation_space = env_spaces(self.n_avs, self.n_hvs)

    @property
    def policy_dt(self) -> float:
        return 1.0 / self.config["policy_frequency"]

    # -- episodes -----------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start episode ``options["episode"]`` of run ``seed``. Without a seed: the next episode of
        the current run (the config's ``seed``, else a fresh one). Episode k of seed S is the same
        on every backend (``traffic.state.episode_rng(S, k)``)."""
        options = dict(options or {})
        check_keys("reset option", options, ("episode", "config"))
        gym.Env.reset(self, seed=seed)
        if "config" in options:
            self.configure(options["config"])
        if seed is not None:
            self.run_seed = resolve_seed(seed)
            episode = options.get("episode", 0)
        else:
            if self.run_seed is None:
                self.run_seed = resolve_seed(self.config["seed"])
            episode = options.get("episode", self.episode + 1)
        self.episode = check_int("episode", episode, low=0)
        self.define_spaces()
        self.time = self.steps = 0
        self.done = False
        self._clear_outcome()
        self._rng = episode_rng(self.run_seed, self.episode)
        self._reset()
        state = self.traffic_state()
        self.recorder = Recorder(dt=self.policy_dt, meta=self._meta())
        self.recorder.add(state)
        if self.viewer is not None:
            self._set_observer()
        obs = self._observe(state)
        info = self._info(state, (0.0,) * self.n_avs, (False,) * self.n_avs)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _clear_outcome(self) -> None:
        """No mission outcome yet, the episode not ended."""
        self.mission_status = "running"
        self.mission_time = self.mission_decision_time = float("nan")
        self.episode_terminated = self.episode_truncated = False

    def _reset(self) -> None:
        self._make_road()
        self._make_vehicles()

    def _make_road(self) -> None:
        self.road = build_road(self.layout, np_random=self._rng, record_history=self.config["show_trajectories"])

    def _make_vehicles(self) -> None:
        """Vehicles from ``initial_conditions`` then ``resolve_behavior`` on the episode's generator."""
        c, lay = self.config, self.layout
        start = episode_start(self.options, self._rng)
        ic, params = start.conditions, start.hv_params
        self.vehicles = []
        for i in range(self.n_vehicles):
            position = [float(ic.x[i]), float(ic.lane[i]) * lay.lane_width]
            is_mission = bool(ic.is_mission[i])
            goal = lay.kind if is_mission else None
            if ic.kind[i] == "AV":
                v = ScenarioAV(
                    self.road,
                    position,
                    speed=float(ic.speed[i]),
                    is_mission=is_mission,
                    goal=goal,
                    target_speeds=c["av_target_speeds"],
                )
            else:
                v = DriverVehicle(
                    self.road,
                    position,
                    params[i - self.n_avs],
                    speed=float(ic.speed[i]),
                    is_mission=is_mission,
                    goal=goal,
                )
            if is_mission and lay.kind.has_exit_rule and ic.kind[i] == "HV":
                v.swerve_at_ramp = self.options.resolved_exit_rule == "swerve_at_ramp"
            if is_mission and lay.kind.on_ramp:  # the urgent merge, near the on-ramp's end
                v.urgent_distance, v.urgent_braking = c["urgent_merge_distance"], c["urgent_merge_braking"]
                v.merge_end = lay.aux_end
            v.index, v.present, v.speed_floor = i, bool(ic.present[i]), c["speed_floor"]
            if v.present:  # an HV above this episode's count (mixed traffic) never enters the road
                self.road.vehicles.append(v)
            self.vehicles.append(v)
        self.controlled_vehicles = self.vehicles[: self.n_avs]
        self.mission_vehicle = self.vehicles[ic.mission_index] if ic.mission_index >= 0 else None
        if self.mission_vehicle is not None:
            self.mission_vehicle.color = MISSION_COLOR
        self.hv_params = params

    def _mission_params(self) -> DriverParams | None:
        return self.options.mission_params()

    def _meta(self) -> dict[str, Any]:
        b = self.config["behavior"]
        return {
            "scenario": self.scenario,
            "backend": "highway",
            "seed": self.run_seed,
            "episode": self.episode,
            "behavior": b if isinstance(b, str) else "custom",
            "n_avs": self.n_avs,
            "n_hvs": self.n_hvs,
            "mission": self.config["mission"],
        }

    # -- stepping -----------------------------------------------------------------------------
    def _check_action(self, action) -> tuple[int, ...] | None:
        if action is None:
            return None
        if np.isscalar(action):
            action = (action,)
        action = tuple(np.asarray(action).reshape(-1).tolist())
        if len(action) != self.n_avs:
            raise ValueError(f"action must hold one meta-action per AV ({self.n_avs}), got {len(action)}")
        for a in action:
            if isinstance(a, bool) or not float(a).is_integer() or not 0 <= a < len(ACTIONS):
                raise ValueError(f"action {a!r} is not a meta-action index 0..4 ({', '.join(ACTIONS)})")
        return tuple(int(a) for a in action)

    def step(self, action=None):
        """Advance one policy step. ``action``: one meta-action index per AV (``traffic.state.ACTIONS``),
        or ``None`` for the scripted IDM autopilot."""
        if self.road is None:
            raise RuntimeError("call reset() before step()")
        if self.episode_terminated or self.episode_truncated:
            raise RuntimeError("the episode has ended; call reset()")
        actions = self._check_action(action)
        for av in self.controlled_vehicles:
            av.autopilot = actions is None
        frames = self.config["simulation_frequency"] // self.config["policy_frequency"]
        dt = 1.0 / self.config["simulation_frequency"]
        for frame in range(frames):
            if frame == 0 and actions is not None:
                for av, a in zip(self.controlled_vehicles, actions):
                    if av.present:
                        av.act(ACTIONS[a])
            self.road.act()
            self.road.step(dt)
            self.steps += 1
            self._after_sub_step(self.steps * dt)
            if self._frames is not None and self.steps % self._frame_every == 0:
                self._frames.append(self.render())
        self.time = self.steps * dt
        state = self.traffic_state()
        self.recorder.add(state)
        rewards = self._agent_rewards(state)
        agents_terminated = self._agents_terminated(state)
        self.episode_terminated = bool(self._is_terminated())
        self.episode_truncated = bool(self._is_truncated()) and not self.episode_terminated
        obs = self._observe(state)
        reward = self._reward(rewards)
        info = self._info(state, rewards, agents_terminated)
        if self.render_mode == "human":
            self.render()
        return obs, reward, self.episode_terminated, self.episode_truncated, info

    def _after_sub_step(self, t: float) -> None:
        """Vehicles past the end of their road leave; the mission resolves."""
        lay, net = self.layout, self.road.network
        left = False
        for v in self.vehicles:
            if not v.present:
                continue
            if v.position[0] > lay.kind.road_end(v.position[0], v.lane_number == net.n_main, lay):
                v.present = False
                self.road.vehicles.remove(v)
                left = True
        if left:
            self.road.invalidate()
        mv = self.mission_vehicle
        if mv is None:
            return
        if np.isnan(self.mission_decision_time) and self._mission_decided(mv):
            self.mission_decision_time = t
        if self.mission_status == "running":
            if mv.crashed:
                self.mission_status, self.mission_time = "failed", t
            elif self._mission_reached(mv):
                self.mission_status, self.mission_time = "success", t

    def _mission_decided(self, v) -> bool:
        """The authors' mission decision: the target lane is on the goal's side (merge: a main
        lane; exit: the exit lane)."""
        return bool(self.layout.kind.decided(v.target_lane_number, self.road.network.n_main))

    def _mission_reached(self, v) -> bool:
        """merge: on a main lane past the merge section; exit: on the off-ramp (aux lane past aux_end)."""
        return bool(self.layout.kind.reached(v.position[0], v.lane_number == self.road.network.n_main, self.layout))

    def _agent_rewards(self, state: TrafficState) -> tuple[float, ...]:
        return agent_rewards(state, self.config, self.policy_dt)

    def _agents_terminated(self, state: TrafficState) -> tuple[bool, ...]:
        return agents_done(state)

    def _reward(self, rewards: Sequence[float]) -> float:
        """The scalar gymnasium reward: the mean of the per-AV rewards (0 without AVs)."""
        return mean_reward(rewards)

    def _is_terminated(self) -> bool:
        """The mission vehicle crashed, every AV is done (with AVs), or, with
        ``end_on_mission_success``, the mission succeeded."""
        end = self.config["end_on_crash"]
        if self.mission_vehicle is not None and self.mission_vehicle.crashed and mission_crash_ends(end):
            return True
        if self.controlled_vehicles and all(av.crashed or not av.present for av in self.controlled_vehicles):
            return True
        if end == "any" and any(v.crashed for v in self.vehicles):
            return True
        if av_crash_ends(end) and any(av.crashed for av in self.controlled_vehicles):
            return True
        return bool(self.config["end_on_mission_success"] and self.mission_status == "success")

    def _is_truncated(self) -> bool:
        return self.time >= self.config["duration"] - 1e-9

    # -- views --------------------------------------------------------------------------------
    def traffic_state(self) -> TrafficState:
        """The ``TrafficState`` (B = 1) of the current instant."""
        n = self.n_vehicles
        x, y, speed, heading = (np.zeros((1, n)) for _ in range(4))
        lane = np.full((1, n), -1, dtype=np.int64)
        target_lane = np.full((1, n), -1, dtype=np.int64)
        present = np.zeros((1, n), dtype=bool)
        crashed = np.zeros((1, n), dtype=bool)
        target_speed = np.full((1, n), np.nan)
        for i, v in enumerate(self.vehicles):
            x[0, i], y[0, i] = v.position
            speed[0, i], heading[0, i] = v.speed, v.heading
            present[0, i], crashed[0, i] = v.present, v.crashed
            if v.present:
                lane[0, i], target_lane[0, i] = v.lane_number, v.target_lane_number
            if i < self.n_avs:
                target_speed[0, i] = v.target_speed
        is_av = np.arange(n) < self.n_avs
        is_mission = np.array([v is self.mission_vehicle for v in self.vehicles], dtype=bool)
        return TrafficState.from_speed_heading(
            speed,
            heading,
            x=x,
            y=y,
            lane=lane,
            target_lane=target_lane,
            present=present,
            crashed=crashed,
            target_speed=target_speed,
            is_av=is_av,
            is_mission=is_mission,
            time=np.array([float(self.time)]),
            mission_done=np.array([self.mission_status == "success"]),
            mission_time=np.array([self.mission_time if self.mission_status == "success" else np.nan]),
            episode=np.array([self.episode]),
            layout=self.layout,
            mission_decision_time=np.array([self.mission_decision_time]),
        )

    def _observe(self, state: TrafficState) -> np.ndarray:
        return kinematics_observation(state, self.n_avs)

    def _info(self, state: TrafficState, rewards, agents_terminated) -> dict[str, Any]:
        return {
            "agents_rewards": tuple(rewards),
            "agents_terminated": tuple(agents_terminated),
            "mission_status": self.mission_status,
            "crashed": bool(state.crashed.any()),
            "time": float(self.time),
            "seed": self.run_seed,
            "episode": self.episode,
        }

    def trajectory(self) -> Trajectory:
        """The episode so far as a ``Trajectory`` (one frame per policy step)."""
        return self.recorder.build(final=self.episode_terminated or self.episode_truncated)

    # -- rendering ----------------------------------------------------------------------------
    def _set_observer(self) -> None:
        # Follow the first AV (highway-env's default) or, without AVs, the mission vehicle.
        if self.viewer is not None:
            self.viewer.observer_vehicle = None if self.controlled_vehicles else self.mission_vehicle

    def render(self):
        if self.render_mode == "rgb_array" and self.viewer is None:
            os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
            from highway_env.envs.common.graphics import EnvViewer

            self.viewer = EnvViewer(self)
            self.viewer.enabled = True  # highway-env disables drawing under the dummy video driver
            self._set_observer()
        return super().render()

    def capture_frames(self, every: int = 1) -> list:
        """Collect an rgb frame every ``every`` simulation steps from now on (for GIFs)."""
        if self.render_mode != "rgb_array":
            raise ValueError("capture_frames needs render_mode='rgb_array'")
        self._frames, self._frame_every = [self.render()], max(1, int(every))
        return self._frames


class MergeEnv(ScenarioEnv):
    """``socialdrive/merge-v0`` (f_m): the mission vehicle merges from the on-ramp."""

    scenario = "merge"


class ExitEnv(ScenarioEnv):
    """``socialdrive/exit-v0`` (f_e): the mission vehicle takes the off-ramp."""

    scenario = "exit"


class HighwayEnv(ScenarioEnv):
    """``socialdrive/highway-v0``: the merge road without a mission vehicle (nobody on the ramp):
    driving among the HVs without a mission, e.g. to pre-train AVs before a mission scenario."""

    scenario = "highway"


ENV_CLASSES = {"merge": MergeEnv, "exit": ExitEnv, "highway": HighwayEnv}


def env_class(scenario: str) -> type[ScenarioEnv]:
    """The env class of ``scenario``: the gymnasium ids' own, else (a scenario registered in
    ``traffic.kinds`` later) a ``ScenarioEnv`` subclass made for it."""
    if scenario not in ENV_CLASSES:
        kind = scenario_type(scenario)
        ENV_CLASSES[scenario] = type(
            f"{kind.name.title().replace('_', '')}Env", (ScenarioEnv,), {"scenario": kind.name, "__doc__": kind.__doc__}
        )
    return ENV_CLASSES[scenario]


register()


def write_gif(frames: Sequence[np.ndarray], path: str | os.PathLike, fps: float = 5.0) -> Path:
    """Write rgb frames as a GIF atomically."""
    import imageio.v2 as imageio

    frames = list(frames)
    return atomic_write(path, lambda tmp: imageio.mimsave(tmp, frames, format="GIF", duration=1.0 / fps, loop=0))


def render_episode(
    env: ScenarioEnv, path: str | os.PathLike, seed: int | None = None, episode: int = 0, fps: float = 5.0, policy=None
) -> Path:
    """Run one episode of ``env`` (AVs on autopilot, or ``policy(obs, info) -> actions``) and write
    it as a GIF at ``fps`` frames per second of simulated time."""
    if env.render_mode != "rgb_array":
        raise ValueError("render_episode needs an env made with render_mode='rgb_array'")
    obs, info = env.reset(seed=seed, options={"episode": episode})
    every = max(1, int(round(env.config["simulation_frequency"] / fps)))
    frames = env.capture_frames(every)
    done = False
    while not done:
        obs, _, terminated, truncated, info = env.step(None if policy is None else policy(obs, info))
        done = terminated or truncated
    env._frames = None
    return write_gif(frames, path, fps=env.config["simulation_frequency"] / every)
