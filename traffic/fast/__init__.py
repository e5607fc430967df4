"""The fast backend: B episodes of a scenario stepped at once as arrays of shape (B, N).

``simulator`` (``FastSimulator``, the batched simulator), ``state`` (``FastState``: every array
of the running episodes, in one dataclass; ``FastRoad``: the static road), ``decisions`` (the
vehicles' decision rules), ``paths`` (the numpy and numba implementations of the hot loops
behind one interface, chosen once), ``kernels`` (array forms of highway-env's controllers,
kinematics and collision geometry), ``numba_kernels`` (their compiled forms) and ``env``
(``FastScenarioEnv``, the single-episode gymnasium env).
"""

from .env import FastScenarioEnv
from .paths import default_kernels, make_kernels
from .simulator import FastSimulator

__all__ = ["FastSimulator", "FastScenarioEnv", "default_kernels", "make_kernels"]
