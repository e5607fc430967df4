"""``ScenarioOptions``: every option of a scenario, defined once for both backends.

The highway backend (``traffic.highway.ScenarioEnv``, a gymnasium ``config=`` dict) and the fast
backend (``traffic.fast.FastSimulator``, keyword options) both build one of these and read their
options from it; the highway env's ``default_config()`` is ``ScenarioOptions``' defaults plus its
reward and render keys. Options are validated once, on construction, with one ``ValueError`` line
naming the field, the value and what is accepted.

Road options are ``RoadLayout``'s fields (``lanes``, ``aux_end`` ...); ``None`` takes the chosen
``layout``'s value (``scenarios.default_layout``). ``duration`` and ``av_target_speeds`` left at
``None`` take the layout's (``scenarios.layout_defaults``).

>>> opts = ScenarioOptions(scenario="merge", layout="paper", n_hvs=11)
>>> opts.road.aux_end, opts.resolved_duration
(330.0, 18.0)
>>> opts.replace(n_avs=0).n_avs
0
>>> ScenarioOptions.from_dict({"n_avs": 2, "lane": 3})  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
ValueError: unknown scenario option(s) lane; accepted: scenario, layout, n_avs, ...
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .checks import check_choice, check_int, check_keys
from .kinds import scenario_type
from .option_checks import (
    END_ON_CRASH,
    EXIT_RULES,
    check_av_target_speeds,
    check_gap_scale,
    check_hv_count,
    check_speed_floor,
    check_unit_interval,
    check_urgent_merge,
)
from .params import DriverParams
from .scenarios import (
    LAYOUTS,
    MISSIONS,
    URGENT_MERGE_BRAKING,
    Behavior,
    RoadLayout,
    default_layout,
    layout_defaults,
    mission_driver,
    mission_of,
)
from .starts import GAP_SCALE, episode_start, resolve_traffic

#: ``RoadLayout``'s fields that are scenario options (all but ``scenario``; ``layout`` included).
ROAD_FIELDS = tuple(f for f in RoadLayout.__dataclass_fields__ if f != "scenario")


def _road_field():
    # The road options' defaults are None (the layout's value); their types are RoadLayout's.
    return field(default=None, metadata={"road": True})


@dataclass(frozen=True)
class ScenarioOptions:
    """Every option of a scenario (both backends accept exactly these)."""

    scenario: str = "merge"  # SCENARIOS: merge (f_m) | exit (f_e) | highway (no mission)
    layout: str = "dense"  # LAYOUTS: dense | paper (the authors' public configuration)
    n_avs: int = 4
    n_hvs: int | str = 18  # HVs (the mission HV included): a count, or "LO-HI" drawn per episode (mixed)
    traffic: str | None = None  # the start rule (traffic.starts.TRAFFIC_RULES); None: the layout's
    mission: str = "HV"  # the mission vehicle: "HV" (vehicle n_avs) | "AV" (av_0) | "none"
    behavior: Behavior = "moderate"  # preset name | "mixed" | DriverParams | tuple (one per HV)
    presets: Mapping[str, DriverParams] | None = None  # name -> DriverParams (None: the paper's Table 3)
    # the mission HV's preset | DriverParams | None (its own draw) | "auto" (scenarios.mission_driver)
    mission_behavior: Any = "auto"
    av_target_speeds: tuple[float, ...] | None = None  # [m/s] the AVs' FASTER / SLOWER grid; None: the layout's
    speed_floor: float | None = (
        None  # [m/s] no vehicle that has not crashed drives slower; None: the layout's (paper 10, dense 0)
    )
    driver_spread: float = 0.0  # relative sd of each HV's fields around its preset (0: identical drivers)
    preset_spread: Mapping[str, Mapping[str, float]] | None = None  # a presets file's per-field sd (wins)
    gap_scale: tuple[float, float] = GAP_SCALE  # mixed: each start gap is U(lo, hi) x the equilibrium gap
    exit_rule: str | None = None  # EXIT_RULES; None: the traffic's (platoon: the authors' swerve_at_ramp)
    urgent_merge_distance: float = 0.0  # [m] merge: within it of the lane end the merger forces in; 0 off
    urgent_merge_braking: float = URGENT_MERGE_BRAKING  # [m/s^2] ... accepting a follower braking up to this
    simulation_frequency: int = 15  # [Hz]
    policy_frequency: int = 1  # [Hz]
    duration: float | None = None  # [s]; None: the layout's (dense 20, paper 18)
    end_on_mission_success: bool = False
    end_on_crash: str = "all_avs"  # which crash ends an episode besides the mission vehicle's (END_ON_CRASH)
    # -- road (RoadLayout's fields; None: the layout's value) --
    lanes: int | None = _road_field()
    lane_width: float | None = _road_field()
    length: float | None = _road_field()
    aux_start: float | None = _road_field()
    aux_end: float | None = _road_field()
    ramp_start: float | None = _road_field()
    ramp_end: float | None = _road_field()
    spawn_start: float | None = _road_field()
    spawn_end: float | None = _road_field()
    spawn_spacing: float | None = _road_field()
    spawn_speed: tuple[float, float] | None = _road_field()
    mission_x: float | None = _road_field()
    mission_speed: float | None = _road_field()
    av_spawn_x: float | None = _road_field()
    av_spawn_spacing: float | None = _road_field()
    av_spawn_speed: float | None = _road_field()
    spawn_jitter: float | None = _road_field()
    mission_x_jitter: float | None = _road_field()
    mission_speed_jitter: float | None = _road_field()
    hv_lane_changes: bool | None = _road_field()
    #: The road these options build (``default_layout``), set on construction.
    road: RoadLayout = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        put = lambda name, value: object.__setattr__(self, name, value)  # noqa: E731 (frozen)
        scenario_type(self.scenario)  # the live registry (traffic.kinds)
        check_choice("layout", self.layout, LAYOUTS)
        check_choice("mission", self.mission, MISSIONS)
        check_choice("end_on_crash", self.end_on_crash, END_ON_CRASH)
        put("n_avs", check_int("n_avs", self.n_avs, low=0))
        put("n_hvs", check_hv_count(self.n_hvs))
        if self.exit_rule is not None:
            check_choice("exit_rule", self.exit_rule, EXIT_RULES)
        put("traffic", self.traffic if self.traffic is None else str(self.traffic))
        resolve_traffic(self.traffic, self.layout)
        if isinstance(self.n_hvs, str) and self.resolved_traffic != "mixed":
            raise ValueError(
                f"n_hvs={self.n_hvs!r} (a range) needs traffic='mixed'; the {self.resolved_traffic!r} "
                f"start has a fixed count"
            )
        put("driver_spread", check_unit_interval("driver_spread", self.driver_spread))
        put("gap_scale", check_gap_scale(self.gap_scale))
        sim_f = check_int("simulation_frequency", self.simulation_frequency, low=1)
        pol_f = check_int("policy_frequency", self.policy_frequency, low=1)
        if sim_f % pol_f:
            raise ValueError(f"simulation_frequency={sim_f} must be a multiple of policy_frequency={pol_f}")
        put("simulation_frequency", sim_f)
        put("policy_frequency", pol_f)
        if self.duration is not None:
            try:
                duration = float(self.duration)
            except (TypeError, ValueError):
                duration = float("nan")
            if not duration > 0 or not math.isfinite(duration):
                raise ValueError(f"duration={self.duration!r} must be a number of seconds > 0 (or None: the layout's)")
            put("duration", duration)
        if self.av_target_speeds is not None:
            put("av_target_speeds", check_av_target_speeds(self.av_target_speeds))
        if self.speed_floor is not None:
            put("speed_floor", check_speed_floor(self.speed_floor))
        if self.preset_spread is not None:
            put(
                "preset_spread",
                {str(k): {str(f): float(v) for f, v in d.items()} for k, d in self.preset_spread.items()} or None,
            )
        d, b = check_urgent_merge(self.urgent_merge_distance, self.urgent_merge_braking)
        put("urgent_merge_distance", d)
        put("urgent_merge_braking", b)
        if self.presets is not None and (
            not isinstance(self.presets, Mapping) or not all(isinstance(p, DriverParams) for p in self.presets.values())
        ):
            raise ValueError("presets must map preset names to DriverParams (see traffic.presets.load)")
        if not isinstance(self.behavior, (str, DriverParams)):
            put("behavior", tuple(self.behavior))
        if self.spawn_speed is not None:
            put("spawn_speed", tuple(self.spawn_speed))
        road = {k: getattr(self, k) for k in ROAD_FIELDS if getattr(self, k) is not None}
        put("road", default_layout(self.scenario, **road))
        # Fail now, not at the first episode: bad behaviour names, a list of the wrong length, or
        # more vehicles than the road holds.
        episode_start(self, np.random.default_rng(0))
        self.mission_params()

    # -- what the options resolve to ------------------------------------------------------------
    @property
    def resolved_mission(self) -> str:
        """``mission``, or ``"none"`` in the ``highway`` scenario (it has no mission vehicle)."""
        return mission_of(self.scenario, self.mission)

    @property
    def max_hvs(self) -> int:
        """The most HVs an episode holds (the vehicle arrays' HV columns)."""
        return self.hv_range[1]

    @property
    def hv_range(self) -> tuple[int, int]:
        """(lo, hi): the HV count's range (lo == hi for a fixed count)."""
        if isinstance(self.n_hvs, str):
            lo, hi = self.n_hvs.split("-")
            return int(lo), int(hi)
        return self.n_hvs, self.n_hvs

    @property
    def resolved_traffic(self) -> str:
        """The start rule: ``traffic``, else the layout's (``traffic.starts.DEFAULT_TRAFFIC``)."""
        return resolve_traffic(self.traffic, self.layout)

    @property
    def resolved_speed_floor(self) -> float:
        """[m/s] ``speed_floor``, else the layout's (the authors' 10 on ``paper``, 0 on ``dense``)."""
        return self._or_layout_default("speed_floor")

    @property
    def resolved_exit_rule(self) -> str:
        """``exit_rule``, else the authors' ``swerve_at_ramp`` under their ``platoon`` start and
        ``lane_change`` (the physical rule) under every other."""
        if self.exit_rule is not None:
            return self.exit_rule
        return "swerve_at_ramp" if self.resolved_traffic == "platoon" else "lane_change"

    @property
    def resolved_duration(self) -> float:
        """[s] ``duration``, else the layout's."""
        return self._or_layout_default("duration")

    @property
    def resolved_av_target_speeds(self) -> tuple[float, ...]:
        """[m/s] ``av_target_speeds``, else the layout's."""
        return self._or_layout_default("av_target_speeds")

    def _or_layout_default(self, name: str) -> Any:
        """Option ``name`` as given, else (None) its layout's default (``scenarios.layout_defaults``)."""
        value = getattr(self, name)
        return value if value is not None else layout_defaults(self.layout)[name]

    def mission_params(self) -> DriverParams | None:
        """The mission HV's driver from ``mission_behavior`` (``scenarios.mission_driver``)."""
        return mission_driver(self.mission_behavior, self.road, self.presets)

    # -- conversions ----------------------------------------------------------------------------
    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Every option's name, in order."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.init)

    def to_dict(self) -> dict[str, Any]:
        """Option name -> value (road options left at None included), the input of ``from_dict``
        and the keywords of ``traffic.make_simulator`` / ``traffic.make_env``."""
        return {name: getattr(self, name) for name in self.names()}

    @classmethod
    def from_dict(cls, options: Mapping[str, Any]) -> "ScenarioOptions":
        """Options from a mapping of option names; an unknown name is a ``ValueError`` naming it."""
        check_keys("scenario option", options, cls.names())
        return cls(**options)

    def replace(self, **changes) -> "ScenarioOptions":
        """A copy with ``changes`` (validated as on construction)."""
        return self.from_dict({**self.to_dict(), **changes})
