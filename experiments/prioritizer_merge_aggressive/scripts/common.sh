# Sourced by the training and evaluation scripts of the merge / aggressive-HV experiments
# (this folder, ../../crash_weight, ../../altruism_vs_egoism): the repository root (found from
# this file's place in the checkout), the socialdrive command and the training settings they share.
# Run folders go to runs/ (git-ignored); paths in the results are relative to the repository root.
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/../../.." && pwd)"
cd "$ROOT" || exit 1
# The checkout's virtualenv when there is one, else socialdrive and python3 on PATH.
SOCIALDRIVE="$ROOT/.venv/bin/socialdrive"
[ -x "$SOCIALDRIVE" ] || SOCIALDRIVE=socialdrive
PYTHON="$ROOT/.venv/bin/python"
[ -x "$PYTHON" ] || PYTHON=python3
# The standard profile (merge, aggressive HVs) on the fast backend, 1,000 training episodes and
# mu = 0: the mission reward w_M / d^mu is the full mission weight for every AV that perceives the
# accomplished merge (with mu = 1 it was about 25x smaller than the social speed terms per
# episode; see reward_scale.py). A later --set overrides one of these.
COMMON=(--profile standard --set backend=fast --set "episodes=${EPISODES:-1000}" --set eps_decay_episodes=600
        --set updates_per_step=2 --set net_kernel_along=3 --set net_stride_along=2 --set mu=0 --no-progress)
stamp() { echo "$(date -u +%FT%TZ) $*"; }
