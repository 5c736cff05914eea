"""`bench demo`: the main job on the simulated bench."""

from __future__ import annotations


def register(sub) -> None:
    p = sub.add_parser("demo", help="run the demo campaign on the simulated bench",
                       description="Run the demo campaign on the simulated bench.")
    p.add_argument("--out", help="output directory (default logs/demo-<time>)")
    p.add_argument("--seed", type=int, default=1, help="random seed of the simulated bench")
    p.set_defaults(func=run)


def run(args) -> int:
    print("continuum-bench demo: models not built yet")
    return 0
