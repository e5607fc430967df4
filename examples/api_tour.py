"""A tour of socialdrive from a script, through ``import socialdrive`` only (runs from any folder):

1. simulate merge with aggressive HVs and scripted AVs (the guide policy, then the IDM autopilot);
2. classify a driver given as a dict of DriverParams fields;
3. evaluate a shipped network found by its study cell, against its reference numbers.

    python examples/api_tour.py          # about 30 s on one core
"""

import time

import socialdrive as sd


def pct(rate: float) -> str:
    return f"{100 * rate:5.1f} %"


def main() -> None:
    t0 = time.time()
    print(
        f"socialdrive {sd.__version__}: backend {sd.DEFAULT_BACKEND}, layout {sd.DEFAULT_LAYOUT}, "
        f"evaluation seed {sd.EVAL_SEED}"
    )

    print("\n1. merge, aggressive HVs, 4 scripted AVs, 100 episodes (seed 0)")
    for policy in ("guide", "idm"):
        s = sd.simulate("merge", "aggressive", episodes=100, av_policy=policy)
        lo, hi = s["crash_rate_ci"]
        print(
            f"   {policy:5s}  C {pct(s['crash_rate'])} [{100 * lo:.1f}, {100 * hi:.1f}]  "
            f"MF {pct(s['mission_failure_rate'])}  completed {pct(s['mission_completed_rate'])}  "
            f"DT {s['distance_travelled_av']:.1f} m  ({s['n_avs']} AVs + {s['n_hvs']} HVs)"
        )

    print("\n2. classify a driver: 0.5 s headway, 6 m/s² acceleration, the rest moderate")
    c = sd.classify_driver({"time_headway": 0.5, "max_accel": 6.0}, "merge")
    print(
        f"   (lateral, longitudinal) = ({c['lateral']}, {c['longitudinal']}) -> {c['behavior']}  "
        f"(scores {c['score_lateral']:+.2f}, {c['score_longitudinal']:+.2f}; {c['seeds']} seeds, "
        f"SLE_l {c['sle_l']:.4f}, SLE_o {c['sle_o']:.4f})"
    )

    print("\n3. the shipped network of the comparison study's cell 'ours aggressive'")
    net = sd.reference_network("comparison", "ours aggressive")
    print(
        f"   runs/{net.key}: trained on {net.config['scenario']} with {net.config['behavior']} HVs, "
        f"safe_th {net.config['safe_th']} s, {net.config['episodes']} episodes"
    )
    out, ref = net.evaluate(), net.reference
    for key, label in (
        ("crash_rate", "C"),
        ("mission_failure_rate", "MF"),
        ("mission_completed_rate", "completed"),
        ("distance_travelled_av", "DT [m]"),
    ):
        same = "equal" if out[key] == ref[key] else "DIFFERENT"
        print(f"   {label:10s} now {out[key]:9.4f}   reference {ref[key]:9.4f}   {same}")
    print(f"   ({out['episodes']} episodes of seed {net.settings['seed']}, {out['backend']} backend)")
    print(f"\ndone in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
