"""How an episode's vehicles are drawn: the start rules (scenario option ``traffic``).

Both backends start episode ``k`` of seed ``S`` from ``episode_start(options, episode_rng(S, k))``,
so a seed means the same start on either. A rule is one small class with a ``draw`` method; the
registry ``TRAFFIC_RULES`` maps the option's values to them (the next rule is one class here).

Rules (``None``, the default, takes the layout's: ``dense`` -> ``slots``, ``paper`` -> ``platoon``):

- ``slots`` (``dense`` only): random slots of the spawn window on every main lane
  (``scenarios.initial_conditions``), the start of this project's first layout.
- ``equilibrium`` (``paper``): the authors' nominal platoon with a uniform jitter, then every
  vehicle moved apart to its equilibrium gap (``scenarios.spread_to_equilibrium_gaps``). The start
  of the runs trained before this option: the per-vehicle jitter is erased, only the merger's x and
  speed vary between episodes.
- ``platoon`` (``paper``, its default): the authors' start (their
  ``scenario.py::_vehicles_merge_to_highway``): HV i of the platoon at ``i * spawn_spacing`` plus a
  running sum of integer offsets drawn from ``{-J .. J-1}`` (J = ``spawn_jitter``), clipped at
  >= 0; the AVs ahead from ``max(last HV + spawn_spacing + 5, av_spawn_x)`` with running offsets
  of their own, ``av_spawn_spacing`` apart; the merger at ``mission_x + clip(N(0, 1), +-3)`` m and
  ``mission_speed + clip(N(0, 2/3), +-2)`` m/s. On merge a start gap below the follower's safe
  gap ``d0 + v T0`` is resolved as ``resolve_safe_gaps`` says, keeping each vehicle's own offset;
  on exit their start is kept exactly (``traffic.kinds.Exit``; the comment at ``GAP_SCALE`` says why).
- ``mixed`` (``paper``): traffic the AVs cannot escape. The AVs in a random order among the HVs in
  one line on the platoon lane, the front vehicle always an HV; the HV count drawn per episode
  from ``n_hvs`` (``LO-HI``; vehicles above the count are absent, ``present`` False); each gap
  ``U(gap_scale) x`` the follower's equilibrium gap ``d0 + v T0`` (so HV-only traffic does not
  crash); start speeds ``spawn_speed[0] +- MIXED_SPEED_JITTER``; the merger over a wider window
  (``+- MIXED_MISSION_WINDOW`` m, ``+- MIXED_SPEED_JITTER`` m/s; on exit the exiting vehicle
  ``traffic.kinds.MIXED_EXIT_UPSTREAM`` m upstream, so that the exit can be reached), level with a uniformly
  drawn point of the line, moved back where the line would reach past the road's end.

Every rule then draws the drivers (``resolve_behavior``: a preset per HV, ``mixed`` uniformly) and,
with ``driver_spread`` > 0 or a presets file's ``spread``, spreads each HV's fields around its
preset (``spread_drivers``). The mission HV keeps the mission driver.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping, Sequence

import numpy as np

from .params import FIELD_RANGES, DriverParams
from .presets import AV_DRIVER_PARAMS
from .presets import paper as paper_presets
from .scenarios import (
    MAIN_ROAD_START,
    VEHICLE_LENGTH,
    InitialConditions,
    RoadLayout,
    _check_counts,
    initial_conditions,
    mixed_presets,
    resolve_behavior,
    spread_to_equilibrium_gaps,
    vehicle_kinds,
)

if TYPE_CHECKING:  # options imports this module: for the annotations only
    from .options import ScenarioOptions

#: [m/s] ``mixed``: start speeds uniform in ``spawn_speed[0] +- MIXED_SPEED_JITTER`` (AVs too: they
#: drive among the HVs, at the traffic's speed); the merger's speed likewise around ``mission_speed``.
MIXED_SPEED_JITTER = 3.0
#: [m] ``mixed`` merge: the merger's x uniform in ``mission_x +- MIXED_MISSION_WINDOW`` (the authors': +-3).
MIXED_MISSION_WINDOW = 20.0
#: ``mixed``: each start gap is U(lo, hi) x the follower's equilibrium gap d0 + v T0.
GAP_SCALE = (0.8, 1.6)
#: The authors' merger: N(0, 1) m and N(0, 2/3) m/s, clipped at the layout's jitters (3 m, 2 m/s).
MISSION_X_SD, MISSION_SPEED_SD = 1.0, 2.0 / 3.0
#: The authors' exit start is kept as drawn (``traffic.kinds.Exit``: no offsets, no
#: ``resolve_safe_gaps``): an HV platoon 7.27 m apart that the exiting vehicle cannot enter, which is
#: what their exit figures come from (measured: idle AVs MF 100 % for every authors' preset, theirs
#: 100 / 98 / 98 %); the HVs brake at the start, as in their runs.


@dataclass
class EpisodeStart:
    """One episode's start: the vehicles (``InitialConditions``, with ``present``) and one
    DriverParams per HV (vehicle order; the mission HV's entry is the mission driver)."""

    conditions: InitialConditions
    hv_params: list[DriverParams]

    @property
    def n_hvs(self) -> int:
        """HVs on the road in this episode (``mixed`` draws the count)."""
        c = self.conditions
        return int(((c.kind == "HV") & c.present).sum())


def equilibrium_gap(params: DriverParams, speed: float) -> float:
    """[m] bumper-to-bumper gap a follower keeps at ``speed`` [m/s] behind a leader at the same
    speed, IDM's desired gap without the approach term: ``s* = d0 + v T0``.

    >>> equilibrium_gap(DriverParams(min_gap=2.0, time_headway=1.0), 25.0)
    27.0
    """
    return float(params.min_gap + speed * params.time_headway)


def resolve_safe_gaps(
    x: np.ndarray, offsets: np.ndarray, safe: np.ndarray, offset_low: float, anchor: int
) -> np.ndarray:
    """Positions of one lane's line (front to back) with every centre spacing at least safe.

    ``x`` (n,) the drawn positions, front first; ``offsets`` (n - 1,) the random part of each
    spacing ``x[k] - x[k + 1]`` (the running offset added there), ``safe`` (n - 1,) the safe centre
    spacing of each follower
    (length + d0 + v T0). A spacing that is safe stays as drawn; one below safe becomes
    ``safe + (offset - offset_low)``, so each vehicle keeps its own random offset (0 .. range above
    the safe gap) instead of all of them collapsing onto the same gap. Vehicle ``anchor`` stays
    where it is; those ahead move forward, those behind move back.

    >>> resolve_safe_gaps(np.array([20.0, 10.0, 0.0]), np.array([0.0, -2.0]), np.array([12.0, 5.0]),
    ...                   -2.0, anchor=1).tolist()
    [24.0, 10.0, 0.0]
    """
    spacing = x[:-1] - x[1:]
    resolved = np.where(spacing >= safe, spacing, safe + (offsets - offset_low))
    out = np.array(x, dtype=float)
    for k in range(anchor - 1, -1, -1):
        out[k] = out[k + 1] + resolved[k]
    for k in range(anchor + 1, len(out)):
        out[k] = out[k - 1] - resolved[k - 1]
    return out


def spread_drivers(
    params: Sequence[DriverParams],
    names: Sequence[str | None],
    rng: np.random.Generator,
    relative: float,
    absolute: Mapping[str, Mapping[str, float]] | None = None,
) -> list[DriverParams]:
    """Driver heterogeneity: each field of driver ``i`` drawn from N(value, sd), clipped into
    ``FIELD_RANGES`` (an open bound by 1e-6 of the range). ``sd`` is the presets file's
    per-field ``absolute[names[i]][field]`` where given (in the field's units), else
    ``relative x |value|``. One draw per driver and field, in ``FIELD_RANGES`` order (drawn for
    every driver, so which drivers are spread does not shift the others' draws). Drivers named
    None keep their values.

    >>> p = DriverParams(time_headway=1.0)
    >>> out = spread_drivers([p], ["moderate"], np.random.default_rng(0), 0.0, {"moderate": {"time_headway": 0.1}})
    >>> round(out[0].time_headway, 4), out[0].min_gap
    (1.0105, 2.0)
    """
    absolute = absolute or {}
    z = rng.standard_normal((len(params), len(FIELD_RANGES)))
    out = []
    for i, (p, name) in enumerate(zip(params, names)):
        if name is None or (relative == 0 and not absolute.get(name)):
            out.append(p)
            continue
        values = p.to_dict()
        for j, (field, (low, high, low_inclusive)) in enumerate(FIELD_RANGES.items()):
            sd = absolute.get(name, {}).get(field, relative * abs(values[field]))
            eps = 1e-6 * (high - low)
            values[field] = float(np.clip(values[field] + sd * z[i, j], low if low_inclusive else low + eps, high))
        out.append(DriverParams(**values))
    return out


def _behavior_names(behavior, n: int, rng: np.random.Generator, presets) -> tuple[list[DriverParams], list]:
    """``resolve_behavior`` and, for spreading, the preset name each HV drew (None: not a preset)."""
    if isinstance(behavior, str) and behavior == "mixed":
        names = mixed_presets(presets, n, rng)
        return [presets[name] for name in names], names
    params = resolve_behavior(behavior, n, rng, presets)
    return params, [behavior if isinstance(behavior, str) else None] * n


class StartRule:
    """A start rule: ``draw(options, rng) -> EpisodeStart``. ``layouts``: where it applies."""

    name = ""
    layouts: tuple[str, ...] = ()

    def draw(self, options: "ScenarioOptions", rng: np.random.Generator, behavior=None) -> EpisodeStart:
        raise NotImplementedError

    # -- the drivers, shared by every rule ------------------------------------------------------
    @staticmethod
    def drivers(
        options: "ScenarioOptions",
        ic: InitialConditions,
        rng: np.random.Generator,
        behavior=None,
        spread: bool = True,
    ) -> list[DriverParams]:
        """One DriverParams per HV: the preset draw, then the mission driver in the mission HV's
        entry, then (``spread``) ``spread_drivers`` over the other present HVs."""
        n_avs = options.n_avs
        n_hvs = options.max_hvs
        table = dict(options.presets) if options.presets is not None else paper_presets()
        params, names = _behavior_names(options.behavior if behavior is None else behavior, n_hvs, rng, table)
        mission = options.mission_params()
        if options.resolved_mission == "HV" and mission is not None:
            params[ic.mission_index - n_avs] = mission
        if ic.mission_index >= n_avs:
            names[ic.mission_index - n_avs] = None  # the mission driver keeps its parameters
        if spread and (options.driver_spread > 0 or options.preset_spread):
            names = [nm if ic.present[n_avs + k] else None for k, nm in enumerate(names)]
            params = spread_drivers(params, names, rng, options.driver_spread, options.preset_spread)
        return list(params)


class SlotsStart(StartRule):
    """``dense``: random slots of the spawn window (``scenarios.initial_conditions``)."""

    name, layouts = "slots", ("dense",)

    def draw(self, options, rng, behavior=None):
        ic = initial_conditions(options.road, options.n_avs, options.max_hvs, rng, mission=options.resolved_mission)
        return EpisodeStart(ic, self.drivers(options, ic, rng, behavior))


class EquilibriumStart(SlotsStart):
    """``paper`` before the ``traffic`` option: the nominal platoon (``initial_conditions`` draws it
    on ``paper``, as the slots on ``dense``), spread to equilibrium gaps."""

    name, layouts = "equilibrium", ("paper",)

    def draw(self, options, rng, behavior=None):
        start = super().draw(options, rng, behavior)
        spread_to_equilibrium_gaps(options.road, start.conditions, [AV_DRIVER_PARAMS] * options.n_avs + start.hv_params)
        return start


class PlatoonStart(StartRule):
    """``paper``: the authors' start (module docstring)."""

    name, layouts = "platoon", ("paper",)

    def draw(self, options, rng, behavior=None):
        road = options.road
        n_avs, n_hvs, m = _check_counts(options.n_avs, options.max_hvs, options.resolved_mission)
        n = n_avs + n_hvs
        hvs = [i for i in range(n_avs, n) if i != m]  # platoon HVs, the rearmost first
        scenario = road.kind
        J = int(round(road.spawn_jitter)) if scenario.platoon_offsets else 0
        draw_offsets = (lambda k: rng.integers(-J, J, size=k).astype(float)) if J > 0 else (lambda k: np.zeros(k))
        hv_off, av_off = draw_offsets(len(hvs)), draw_offsets(n_avs)
        x, speed = np.empty(n), np.empty(n)
        pos = 0.0
        for k, i in enumerate(hvs):  # their loop: offset, clip at >= 0, place, advance one spacing
            pos = max(0.0, pos + hv_off[k])
            x[i], speed[i] = pos, road.spawn_speed[0]
            pos += road.spawn_spacing
        pos = max(pos + VEHICLE_LENGTH, road.av_spawn_x) if hvs else road.av_spawn_x
        for k in range(n_avs):
            pos = max(0.0, pos + av_off[k])
            x[k], speed[k] = pos, road.av_spawn_speed
            pos += road.av_spawn_spacing
        lane = np.full(n, road.platoon_lane, dtype=np.int64)
        is_mission = np.zeros(n, dtype=bool)
        if m >= 0:
            mx, mlane = road.mission_start
            if scenario.authors_mission_x is not None:
                mx, dx, dv = 0.0, rng.uniform(*scenario.authors_mission_x), 0.0
            else:
                dx = np.clip(rng.standard_normal() * MISSION_X_SD, -road.mission_x_jitter, road.mission_x_jitter)
                dv = np.clip(
                    rng.standard_normal() * MISSION_SPEED_SD, -road.mission_speed_jitter, road.mission_speed_jitter
                )
            x[m], speed[m], lane[m], is_mission[m] = mx + dx, road.mission_speed + dv, mlane, True
        kind = vehicle_kinds(n_avs, n_hvs)
        ic = InitialConditions(x=x, lane=lane, speed=speed, kind=kind, is_mission=is_mission, mission_index=m)
        params = self.drivers(options, ic, rng, behavior)
        # The line front to back: the AVs (front AV first), then the HVs (front HV first).
        line = list(range(n_avs - 1, -1, -1)) + hvs[::-1]
        if len(line) > 1 and scenario.platoon_resolves_gaps:
            # The random part of each spacing: the offset drawn for its leader.
            offsets = np.r_[av_off[1:][::-1], av_off[:1] if hvs and n_avs else [], hv_off[1:][::-1]]
            everyone = [AV_DRIVER_PARAMS] * n_avs + params
            safe = np.array([VEHICLE_LENGTH + equilibrium_gap(everyone[f], speed[f]) for f in line[1:]])
            anchor = n_avs - 1 if n_avs else 0  # the rearmost AV stays where the authors put it
            x[line] = resolve_safe_gaps(x[line], offsets, safe, -J, anchor)
        return EpisodeStart(ic, params)


class MixedStart(StartRule):
    """``paper``: the AVs among the HVs, counts, gaps and speeds drawn (module docstring)."""

    name, layouts = "mixed", ("paper",)

    def draw(self, options, rng, behavior=None):
        road = options.road
        n_avs, n_max, m = _check_counts(options.n_avs, options.max_hvs, options.resolved_mission)
        n = n_avs + n_max
        lo, hi = options.hv_range
        count = int(rng.integers(lo, hi + 1))
        present = np.ones(n, dtype=bool)
        present[n_avs + count :] = False  # the HVs above this episode's count stay off the road
        kind = vehicle_kinds(n_avs, n_max)
        is_mission = np.zeros(n, dtype=bool)
        x, speed = np.full(n, MAIN_ROAD_START - 100.0), np.zeros(n)
        lane = np.full(n, road.platoon_lane, dtype=np.int64)
        ic = InitialConditions(
            x=x, lane=lane, speed=speed, kind=kind, is_mission=is_mission, mission_index=m, present=present
        )
        params = self.drivers(options, ic, rng, behavior)
        everyone = [AV_DRIVER_PARAMS] * n_avs + params
        hvs = [i for i in range(n_avs, n_avs + count) if i != m]
        members = list(range(n_avs)) + hvs
        # A random order with an HV in front (when there is one): the AVs cannot drive off ahead.
        order = [members[i] for i in rng.permutation(len(members))]
        if hvs and order[0] < n_avs:
            first_hv = next(k for k, v in enumerate(order) if v >= n_avs)
            order.insert(0, order.pop(first_hv))
        v0 = road.spawn_speed[0]
        speed[members] = v0 + rng.uniform(-MIXED_SPEED_JITTER, MIXED_SPEED_JITTER, size=len(members))
        scale = rng.uniform(*options.gap_scale, size=max(len(order) - 1, 0))
        rel = np.zeros(len(order))
        for k in range(1, len(order)):
            f = order[k]
            rel[k] = rel[k - 1] - VEHICLE_LENGTH - scale[k - 1] * equilibrium_gap(everyone[f], speed[f])
        u = rng.uniform(-1.0, 1.0, size=3)
        if m >= 0:
            _, mlane = road.mission_start
            x[m] = road.kind.mixed_mission_x(road) + u[0] * MIXED_MISSION_WINDOW
            speed[m] = road.mission_speed + u[1] * MIXED_SPEED_JITTER
            lane[m], is_mission[m] = mlane, True
            level = x[m]
        else:
            level = road.mission_start[0]
        # The merger level with a uniformly drawn point of the line; the line's rear kept on the road,
        # then its front: a long line (many conservative HVs) drawn level with its rear would reach
        # past the road's end. Only starts that did not fit before move, so trained runs keep theirs.
        front = level + (u[2] + 1.0) / 2.0 * (-rel[-1])
        front = min(max(front, MAIN_ROAD_START + 10.0 - rel[-1]), road.length)
        x[order] = front + rel
        return EpisodeStart(ic, params)


#: The start rules by the option's value.
TRAFFIC_RULES: dict[str, StartRule] = {
    r.name: r for r in (SlotsStart(), EquilibriumStart(), PlatoonStart(), MixedStart())
}
#: Each layout's rule when ``traffic`` is None.
DEFAULT_TRAFFIC = {"dense": "slots", "paper": "platoon"}


def check_fit(road: RoadLayout, start: EpisodeStart, rule: str) -> EpisodeStart:
    """A start whose line reaches behind the main road's start (``MAIN_ROAD_START``) or past its
    end is a ``ValueError`` naming the count: too many vehicles (or gaps too long) for the road."""
    c = start.conditions
    x = c.x[c.present & ~c.is_mission]
    if x.size and (x.min() < MAIN_ROAD_START or x.max() > road.length):
        raise ValueError(
            f"{int(c.present.sum())} vehicles do not fit on the {road.kind.road} road with traffic "
            f"{rule!r}: the line would reach from {x.min():.0f} m to {x.max():.0f} m, the road runs "
            f"from {MAIN_ROAD_START:.0f} to {road.length:.0f} m; lower n_hvs / n_avs"
        )
    return start


def resolve_traffic(traffic: str | None, layout: str) -> str:
    """The start rule of ``traffic`` on ``layout`` (None: the layout's); a rule the layout does not
    take is a ``ValueError`` naming the accepted ones."""
    name = DEFAULT_TRAFFIC[layout] if traffic is None else traffic
    rule = TRAFFIC_RULES.get(name)
    accepted = [r.name for r in TRAFFIC_RULES.values() if layout in r.layouts]
    if rule is None:
        raise ValueError(f"unknown traffic {traffic!r}; accepted on layout {layout!r}: {', '.join(accepted)}")
    if layout not in rule.layouts:
        raise ValueError(f"traffic={traffic!r} does not apply to layout {layout!r}; accepted: {', '.join(accepted)}")
    return name


def episode_start(options: "ScenarioOptions", rng: np.random.Generator, behavior=None) -> EpisodeStart:
    """Episode start of ``options`` from ``rng`` (``traffic.state.episode_rng(seed, episode)``);
    ``behavior`` overrides ``options.behavior`` (a sweep's per-slot behaviour)."""
    rule = options.resolved_traffic
    return check_fit(options.road, TRAFFIC_RULES[rule].draw(options, rng, behavior), rule)
