"""Two runs of ``benchmarks/validity.py`` on the same held-out trajectories, paired row by row.

    .venv/bin/python benchmarks/validity_compare.py BASE/results.json OTHER/results.json \
        [--base-row full] [--rows full shuffled] [--labels "committed model" "fine-tuned"]

Each run's report compares its rows with its own full model; this compares a row of OTHER with
a row of BASE (the full model of two sittings: a model trained further, given other renders, a
committed one), per trajectory: the median difference in cube error at the first frame, the
grasp and the end (OTHER minus BASE, a lost cube counted at 30 cm) with its bootstrap 95%
interval and on how many trajectories OTHER is worse, and the robot PSNR's mean difference.
Both runs must have generated the same trajectories in the same order: results that name them
(``evaluated``) are checked, and refused when they differ.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np

KEYS = (("first_cm", "first frame"), ("grasp_cm", "at the grasp"), ("end_cm", "at the end"))


def _validity():
    spec = importlib.util.spec_from_file_location("validity_benchmark", Path(__file__).with_name("validity.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def read(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise SystemExit(f"{path}: not a readable results.json ({exc}); give the file benchmarks/validity.py "
                         "wrote under its --out")
    if not isinstance(data, dict) or "results" not in data:
        raise SystemExit(f"{path}: no 'results' in it; give the results.json benchmarks/validity.py wrote")
    return data


def compare(base: dict, other: dict, base_row: str, rows: list[str], paired_effect) -> list[dict]:
    """Per row of ``other``: its paired effect against ``base``'s ``base_row`` for each of KEYS
    (a key either run lacks is skipped) and the mean robot PSNR difference."""
    if base.get("evaluated") and other.get("evaluated") and base["evaluated"] != other["evaluated"]:
        raise SystemExit("the two runs generated different trajectories (their 'evaluated' lists differ): "
                         "compare runs of the same --out, or the same seeds, expansion and --evaluate")
    if base_row not in base["results"]:
        raise SystemExit(f"the base run has no row {base_row!r}; it has {sorted(base['results'])}")
    reference = base["results"][base_row]["per"]
    table = []
    for row in rows:
        if row not in other["results"]:
            raise SystemExit(f"the other run has no row {row!r}; it has {sorted(other['results'])}")
        per = other["results"][row]["per"]
        if len(per["first_cm"]) != len(reference["first_cm"]):
            raise SystemExit(f"row {row!r} has {len(per['first_cm'])} trajectories, the base "
                             f"{len(reference['first_cm'])}: not the same evaluation set")
        effects = {key: paired_effect(per[key], reference[key]) for key, _ in KEYS if key in per and key in reference}
        psnr = float(np.mean(np.subtract(per["robot_psnr"], reference["robot_psnr"])))
        table.append({"row": row, "effects": effects, "robot_psnr": psnr})
    return table


def markdown(table: list[dict], label: str, base_label: str) -> str:
    lines = [f"Paired over the same trajectories ({label} minus {base_label}; a lost cube counts 30 cm, a cube lost in both "
             "counts 0; then the median over the trajectories where both show a cube):", "",
             "| row | " + " | ".join(name for _, name in KEYS) + " | robot PSNR |",
             "|---|" + "---|" * (len(KEYS) + 1)]
    for entry in table:
        cells = []
        for key, _ in KEYS:
            e = entry["effects"].get(key)
            cells.append("" if e is None or not e["n"] else
                         f"{e['median']:+.1f} [{e['low']:+.1f}, {e['high']:+.1f}] cm, worse on {e['worse']} of {e['n']}"
                         + (f"; {e['found_median']:+.1f} where both show the cube ({e['found_n']})"
                            if e["found_n"] else "; no cube in both"))
        lines.append(f"| {entry['row']} | " + " | ".join(cells) + f" | {entry['robot_psnr']:+.1f} dB |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("base", type=Path, help="the results.json compared against")
    parser.add_argument("other", type=Path, help="the results.json whose rows are compared")
    parser.add_argument("--base-row", default="full")
    parser.add_argument("--rows", nargs="+", default=["full"], help="rows of OTHER to compare")
    parser.add_argument("--labels", nargs=2, default=("base", "other"), metavar=("BASE", "OTHER"))
    args = parser.parse_args(argv)
    table = compare(read(args.base), read(args.other), args.base_row, args.rows, _validity().paired_effect)
    print(markdown(table, args.labels[1], args.labels[0]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
