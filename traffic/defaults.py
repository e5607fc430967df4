"""The defaults every entry point shares: the commands (``socialdrive simulate``, ``evaluate`` ...),
the gymnasium ids, the library functions behind them and the public API (``socialdrive.api``).

One constant each, so that a script and a command given the same arguments run the same episodes.

>>> DEFAULT_BACKEND, DEFAULT_LAYOUT, RUN_SEED, EVAL_SEED
('fast', 'paper', 0, 10000)
"""

#: The simulator: the vectorised fast backend, which agrees with highway-env episode by episode
#: (``socialdrive validate-backends``) and runs many episodes at once.
DEFAULT_BACKEND = "fast"

#: The road and start: the authors' public configuration, the layout the chapter's studies run on.
DEFAULT_LAYOUT = "paper"

#: The seed of a run of scripted episodes (``simulate``): episode k uses ``episode_rng(seed, k)``.
RUN_SEED = 0

#: The seed of evaluations of a trained network: the studies' ``eval_seed`` (disjoint from the
#: training seeds), so that evaluating a shipped network by default reproduces its reference cell.
EVAL_SEED = 10000
