"""The expansion manifest the benchmarks run: the project's default chain, with its
parameters given (segment -> perturb_keystates -> stitch -> ik -> retime -> feasibility)."""

from __future__ import annotations

from pathlib import Path

import yaml


def write_expansion_manifest(path: Path, *, name: str, reader: str, seed: Path, robot: str,
                             per_seed: int, perturb: dict, workers: int, out: Path,
                             feasibility: dict | None = None) -> Path:
    """Write the manifest to ``path`` (through the process executor) and return ``path``."""
    operators = [{"name": "segment"}, {"name": "perturb_keystates", "params": perturb},
                 {"name": "stitch"}, {"name": "ik"}, {"name": "retime"},
                 {"name": "feasibility", **({"params": feasibility} if feasibility else {})}]
    manifest = {"version": 1, "name": name, "seed": {"reader": reader, "path": str(seed)},
                "embodiment": {"name": robot},
                "expand": {"per_seed": per_seed, "seed": 0, "operators": operators},
                "execution": {"executor": "process", "workers": workers},
                "output": {"path": str(out)}}
    path.write_text(yaml.safe_dump(manifest, sort_keys=False))
    return path
