"""One Ray session per command: connect to a cluster as Ray users do, or start a local Ray.

``ray_session(options, num_cpus)`` is the only place the project calls ``ray.init``; the
calibration sweep, the report runner and the commands all go through it. It lives in
``calibration`` because that is the lowest package that uses Ray (imports run one way: the
reports and the command line may use it, calibration may not import reports).

- ``RayOptions.address`` (``--ray-address``) or else the ``RAY_ADDRESS`` environment variable
  (``auto`` included) connects to a running cluster, with no local-only arguments (``num_cpus``,
  the dashboard); only when neither is given is a local Ray started, with ``num_cpus`` CPUs.
- A cluster that does not answer within ``RayOptions.timeout`` seconds (``--ray-timeout``,
  default 30) is a ``ValueError`` of one line naming the address; Ray's own retry messages of
  that wait are held back.
- A session is reused when Ray is already initialised (a script's or a test's own ``ray.init``,
  or an outer command's session): nested calls neither start nor shut down anything, so a
  command that runs a sweep and then a fit connects once.
- SIGTERM inside the session stops the command like Ctrl-C (``KeyboardInterrupt``): the
  pending tasks are cancelled and the session is shut down on the way out.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping

RAY_MISSING = "--executor ray needs Ray: pip install 'socialdrive[ray]'"
DEFAULT_TIMEOUT = 30.0


@dataclass(frozen=True)
class RayOptions:
    """How the ray executor runs: where (``address``, else ``RAY_ADDRESS``, else a local Ray),
    how long to wait for the cluster, what each task asks of it and how often a failed task is
    retried. ``runtime_env``: Ray's job runtime environment (e.g. ``{"pip": [...]}`` or
    ``{"env_vars": {...}}``) for workers that lack the installed package."""

    address: str | None = None
    timeout: float = DEFAULT_TIMEOUT
    cpus_per_task: float = 1.0
    gpus_per_task: float = 0.0
    retries: int = 0
    runtime_env: Mapping[str, Any] | None = field(default=None, hash=False)

    def __post_init__(self):
        for name, low, strict in (("timeout", 0.0, True), ("cpus_per_task", 0.0, False), ("gpus_per_task", 0.0, False)):
            v = getattr(self, name)
            try:
                v = float(v)
            except (TypeError, ValueError):
                v = float("nan")
            if not (v > low if strict else v >= low):
                flag = "--ray-timeout" if name == "timeout" else "--" + name.replace("_", "-")
                raise ValueError(f"{flag} {getattr(self, name)!r} must be a number {'>' if strict else '>='} {low:g}")
            object.__setattr__(self, name, v)
        if isinstance(self.retries, bool) or not isinstance(self.retries, int) or self.retries < 0:
            raise ValueError(f"--retries {self.retries!r} must be an integer >= 0")
        if self.runtime_env is not None and not isinstance(self.runtime_env, Mapping):
            raise ValueError(f"--ray-runtime-env must be a JSON object, not {self.runtime_env!r}")
        if self.address is not None and not str(self.address).strip():
            raise ValueError("--ray-address is empty; give HOST:PORT, ray://HOST:PORT or auto")

    @property
    def target(self) -> str | None:
        """The cluster to connect to: the flag, else ``RAY_ADDRESS``; None: start a local Ray."""
        return self.address or os.environ.get("RAY_ADDRESS") or None

    def task_options(self) -> dict[str, Any]:
        """The resources one task asks for (``.options(...)`` of a remote function)."""
        opts: dict[str, Any] = {"num_cpus": self.cpus_per_task}
        if self.gpus_per_task:
            opts["num_gpus"] = self.gpus_per_task
        return opts


def with_address(ray_options: RayOptions | None, address: str | None) -> RayOptions:
    """``ray_options`` (default ``RayOptions()``) with ``address`` over its own when one is given:
    the ``ray_address`` argument the sweep, the reports and the ablations take beside their options.

    >>> with_address(RayOptions(retries=1), "auto").address, with_address(None, None).address is None
    ('auto', True)
    """
    ray_options = ray_options or RayOptions()
    return dataclasses.replace(ray_options, address=address) if address else ray_options


def parse_runtime_env(text: str | None) -> dict[str, Any] | None:
    """``--ray-runtime-env``: a JSON object, or the path of a JSON file holding one."""
    if not text:
        return None
    source = text
    if os.path.isfile(text):
        with open(text) as fh:
            source = fh.read()
    try:
        doc = json.loads(source)
    except json.JSONDecodeError as exc:
        raise ValueError(f"--ray-runtime-env {text!r} is neither a JSON object nor a JSON file ({exc.msg})") from None
    if not isinstance(doc, dict):
        raise ValueError(f'--ray-runtime-env {text!r} must be a JSON object, e.g. \'{{"pip": ["socialdrive"]}}\'')
    return doc


def import_ray():
    """Ray, or the one-line ``ValueError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(RAY_MISSING) from None
    return ray


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def one_line(exc: BaseException) -> str:
    """A failed task as one line: a Ray task's error as its cause's (Ray's own first line is a
    traceback header, ``ray::f() (pid=..., ip=...)``); a lost worker's as Ray says it."""
    cause = getattr(exc, "cause", None)
    if isinstance(cause, BaseException) and cause is not exc:
        exc = cause
    return _first_line(exc)


@contextlib.contextmanager
def _stderr_held():
    """Hold back what Ray's C++ core writes to stderr (fd 2) while it connects: it repeats
    'Failed to connect to GCS ...' every few seconds; the caller reports the outcome itself."""
    try:
        sys.stderr.flush()
        saved = os.dup(2)
    except (OSError, ValueError):  # no real stderr (an embedding host): nothing to hold back
        yield
        return
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)


def _init(ray, runtime_env, **how) -> None:
    """``ray.init`` as every session opens it: the workers' logs and Ray's own INFO lines kept off
    the terminal (the commands print their own progress)."""
    ray.init(
        **how,
        log_to_driver=False,
        logging_level=logging.ERROR,
        runtime_env=dict(runtime_env) if runtime_env else None,
    )


def _connect(ray, address: str, timeout: float, runtime_env) -> None:
    """``ray.init(address=...)`` bounded by ``timeout``: Ray itself retries an address that does
    not answer for minutes, blocked in C++ where neither Ctrl-C nor SIGTERM reach Python, so the
    call runs in a helper thread and the main thread waits for it (and stays interruptible)."""
    box: dict[str, BaseException | bool] = {}

    def init():
        try:
            _init(ray, runtime_env, address=address)
            box["ok"] = True
        except BaseException as exc:  # noqa: BLE001 - handed to the main thread
            box["error"] = exc

    helper = threading.Thread(target=init, name="ray-connect", daemon=True)
    deadline = time.monotonic() + timeout
    with _stderr_held():
        helper.start()
        while helper.is_alive() and time.monotonic() < deadline:
            helper.join(0.2)
    if "error" in box:
        raise ValueError(f"cannot connect to the Ray cluster at {address!r} ({_first_line(box['error'])})") from None
    if helper.is_alive():
        # The helper keeps trying in the background (a daemon thread: it does not keep the process up).
        raise ValueError(
            f"the Ray cluster at {address!r} did not answer within {timeout:g} s (is a head running "
            f"there, `ray start --head`? a longer wait: --ray-timeout)"
        )


def _start_local(ray, num_cpus: int | None, runtime_env) -> None:
    try:
        _init(ray, runtime_env, num_cpus=num_cpus, include_dashboard=False)
    except Exception as exc:  # Ray raises ConnectionError, RuntimeError or ValueError here
        raise ValueError(f"cannot start a local Ray ({_first_line(exc)})") from None


def _sigterm_as_interrupt(signum, frame):
    raise KeyboardInterrupt(f"signal {signum}")


@contextlib.contextmanager
def ray_session(options: RayOptions | None = None, num_cpus: int | None = None) -> Iterator[Any]:
    """Yield the ``ray`` module with a session open (module docstring): connect to
    ``options.target`` or start a local Ray with ``num_cpus`` CPUs; shut it down on exit. An
    already initialised Ray is used as it is and left running."""
    options = options or RayOptions()
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    target = options.target
    if target:
        _connect(ray, target, options.timeout, options.runtime_env)
    else:
        _start_local(ray, num_cpus, options.runtime_env)
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)
    try:
        yield ray
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        ray.shutdown()


def scope(executor: str, options: RayOptions | None = None, num_cpus: int | None = None):
    """``ray_session`` for the ray executor, else nothing: ``with scope(executor, ...):``."""
    if executor == "ray":
        return ray_session(options, num_cpus)
    return contextlib.nullcontext()


def wait_one(ray, pending: list, poll: float = 1.0) -> tuple[list, list]:
    """``ray.wait`` for one finished task, in slices of ``poll`` seconds so that Ctrl-C and
    SIGTERM are handled while tasks run."""
    while True:
        done, rest = ray.wait(pending, num_returns=1, timeout=poll)
        if done:
            return done, rest
