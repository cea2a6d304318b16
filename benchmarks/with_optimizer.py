"""Run another benchmark script with other per-frame search defaults (``OptimizerSettings``), for A/B runs.

    .venv/bin/python benchmarks/with_optimizer.py search=compass,max_evals=40 -- \\
        benchmarks/accuracy_calibrate.py --world realistic --scene blocks --only default --frames 20 --jobs 1

Every ``OptimizerSettings()`` the script (and the library under it, worker processes included: joblib's loky
workers re-import the script's modules but receive the settings objects themselves) builds then has these
defaults, so the benchmark runs unchanged with the other search. Values are parsed as int, float or string.
"""

from __future__ import annotations

import dataclasses
import runpy
import sys

from fls3d.calib.settings import OptimizerSettings


def _value(text: str) -> int | float | str:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def main() -> None:
    if len(sys.argv) < 4 or sys.argv[2] != "--":
        raise SystemExit(__doc__)
    overrides = dict(item.split("=", 1) for item in sys.argv[1].split(","))
    names = [field.name for field in dataclasses.fields(OptimizerSettings)]
    defaults = list(OptimizerSettings.__init__.__defaults__ or ())
    if len(defaults) != len(names):
        raise SystemExit("OptimizerSettings has fields without defaults; this wrapper cannot patch it")
    for name, text in overrides.items():
        if name not in names:
            raise SystemExit(f"OptimizerSettings has no field {name!r} (fields: {', '.join(names)})")
        defaults[names.index(name)] = _value(text)
    OptimizerSettings.__init__.__defaults__ = tuple(defaults)
    print(f"OptimizerSettings defaults: {OptimizerSettings()}", flush=True)
    script = sys.argv[3]
    sys.argv = sys.argv[3:]
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
