"""One batched interface over both backends: ``make_simulator(..., backend="highway" | "fast")``.

``backend="highway"`` runs B highway-env episodes (``traffic.highway``) one after another behind the
batched ``BatchedSimulator`` interface of ``traffic.state``; ``backend="fast"`` is the vectorised
simulator of ``traffic.fast``. Both read their options through ``traffic.ScenarioOptions``. Episode ``k`` of a run with seed ``S`` starts identically on both
(see the ``traffic.scenarios`` docstring), and a slot that ends takes the next unused episode index.
"""

from __future__ import annotations

from typing import Mapping

from .checks import check_choice, check_int
from .defaults import DEFAULT_BACKEND
from .kinds import scenario_type
from .params import DriverParams

BACKENDS = ("highway", "fast")


def make_simulator(
    scenario: str,
    behavior,
    num_envs: int = 1,
    n_avs: int = 4,
    n_hvs: int = 18,
    backend: str = DEFAULT_BACKEND,
    seed: int | None = None,
    presets: Mapping[str, DriverParams] | None = None,
    record: bool = False,
    **config,
):
    """A ``BatchedSimulator`` of ``num_envs`` episode slots of a scenario on a backend (default
    ``DEFAULT_BACKEND``, fast, as the commands).

    ``behavior``: a preset name, ``"mixed"``, one DriverParams or a list with one per HV;
    ``config``: the other ``traffic.ScenarioOptions`` (frequencies, duration, road options ...).

    >>> sim = make_simulator("merge", "moderate", n_avs=1, n_hvs=3, seed=0, duration=2)
    >>> state = sim.reset(); state.x.shape
    (1, 4)
    """
    check_choice("backend", backend, BACKENDS)
    num_envs = check_int("num_envs", num_envs, low=1)
    if backend == "highway":
        from .highway import HighwaySimulator as simulator
    else:
        try:
            from .fast import FastSimulator as simulator
        except ImportError as exc:
            raise ValueError(f"backend 'fast' is not available ({exc}); use backend='highway'") from None
    return simulator(
        scenario,
        behavior,
        num_envs=num_envs,
        n_avs=n_avs,
        n_hvs=n_hvs,
        seed=seed,
        presets=presets,
        record=record,
        **config,
    )


def simulator_for_episodes(
    scenario: str, behavior, episodes: int, num_envs: int | None = None, backend: str = DEFAULT_BACKEND, **settings
):
    """``make_simulator`` for a run of episodes 0..episodes-1: on the fast backend ``num_envs`` of
    them at once (default all; the outcomes do not depend on the batch size), on the highway
    backend one at a time (its slots are stepped one after another anyway). ``settings``: the
    other arguments of ``make_simulator`` (``n_avs``, ``n_hvs``, ``seed``, scenario options ...)."""
    if backend != "fast":
        slots = 1
    else:
        slots = int(episodes) if num_envs is None else min(int(num_envs), int(episodes))
    return make_simulator(scenario, behavior, num_envs=slots, backend=backend, **settings)


def make_env(
    scenario: str,
    behavior="moderate",
    n_avs: int = 4,
    n_hvs: int = 18,
    backend: str = "highway",
    seed: int | None = None,
    render_mode: str | None = None,
    **config,
):
    """A single-episode gymnasium env of ``scenario`` (``"merge"`` | ``"exit"``).

    ``behavior``: a preset name, ``"mixed"``, one DriverParams, or a list with one per HV;
    ``config``: any key of ``ScenarioEnv.default_config()`` (the other ``traffic.ScenarioOptions``,
    the per-AV reward ...). Unknown keys are a ``ValueError`` naming them.
    """
    from .highway import ScenarioEnv
    from .highway.env import env_class

    scenario_type(scenario)
    check_choice("backend", backend, BACKENDS)
    if render_mode is not None:
        check_choice("render_mode", render_mode, ScenarioEnv.metadata["render_modes"])
    if backend == "fast":
        if render_mode is not None:
            raise ValueError("the fast backend does not render; use backend='highway' for frames and GIFs")
        from .fast import FastScenarioEnv

        return FastScenarioEnv(scenario, behavior, n_avs=n_avs, n_hvs=n_hvs, seed=seed, **config)
    return env_class(scenario)(
        config={"behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, "seed": seed, **config}, render_mode=render_mode
    )
