"""The whole segmentation experiment (issue 12, paper Table III): train, evaluate on held-out recordings, sweep.

Runs the CLI exactly as a user would and times every stage:

1. ``fls3d segment train`` (default ``--source simulated``: realistic-world recordings on training-only seeds from
   1 000 000 and random layouts; ``--source synthetic`` for the paper's IV.A clouds, ``both`` for both);
2. the held-out recordings of :data:`HELD_OUT` (fixed before any result on them was seen; seeds far below
   the training seeds, at the default turbidity 1, realistic world), each simulated (``fls3d simulate``, or for the
   moved layout the same simulator call with its scene, written as a native dataset) and then scored with
   ``fls3d segment evaluate`` under the simulator's true calibration:

   * ``blocks`` 801, 803, 804: the paper's field in its default layout (never in training), the default piling;
   * ``blocks-moved`` 805: another block arrangement (:data:`fls3d.segment.simulated.HELD_OUT_BLOCKS`), a piling
     and a slab of quay wall where training never puts clutter;
   * ``mixed`` 802: two blocks elsewhere, pipes, a tyre and boulders (cylinders and spheres: no training
     recording holds one), the default piling;

   and before them the development recording :data:`VALIDATION` (``blocks-validation`` 901: another moved layout
   with a piling and a slab where neither training nor the held-out set has clutter), on which session 5 judged
   its design; it is reported apart, not as held out;

3. ``fls3d segment sweep`` over turbidity (seed ``--sweep-seed``, default 1400; its turbidity-1 level is one more
   held-out ``blocks`` recording).

Usage::

    .venv/bin/python benchmarks/segment_experiment.py --out /tmp/segment_experiment [--tnets] [--recordings 40]
    .venv/bin/python benchmarks/segment_experiment.py --out DIR --validation-only   # development: no held-out set

Writes ``OUT/timings.json`` and ``OUT/summary.md`` (the held-out table) and leaves every command's output under
OUT (model/, eval_*/, sweep/). Wall and CPU time (user + system of this process, which runs every command
in-process) are kept per stage: on a shared machine the CPU time is the better guide to an idle one.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import time
from pathlib import Path

from fls3d.cli.app import main

HELD_OUT: tuple[tuple[str, str, int], ...] = (
    ("blocks_801", "blocks", 801),
    ("blocks_803", "blocks", 803),
    ("blocks_804", "blocks", 804),
    ("blocks_moved_805", "blocks-moved", 805),
    ("mixed_802", "mixed", 802),
)
"""``(name, scene, simulator seed)`` of every held-out recording, fixed before any result on them was seen (session
4 developed against seeds 601, 602 and 1200; sessions 3 and 4 had looked at 701-704 and 1300, so those are no
longer held out)."""

VALIDATION: tuple[str, str, int] = ("blocks_validation_901", "blocks-validation", 901)
"""The development recording of session 5 (:data:`fls3d.segment.simulated.VALIDATION_BLOCKS` and its clutter)."""


def _cpu_s() -> float:
    times = os.times()
    return times.user + times.system


def _run(argv: list[str], timings: dict[str, float], name: str) -> None:
    # Wall time, and this process's CPU time (user + system): on a shared machine the wall time depends on the
    # others' load, while the CPU time over the 2 cores bounds what an idle machine needs.
    started, cpu = time.perf_counter(), _cpu_s()
    code = main(argv)
    timings[name] = round(time.perf_counter() - started, 1)
    timings[f"{name}_cpu"] = round(_cpu_s() - cpu, 1)
    print(f"[{name}] {' '.join(argv)} -> exit {code} in {timings[name]} s ({timings[name + '_cpu']} s CPU)", flush=True)
    if code != 0:
        raise SystemExit(f"{name} failed with exit code {code}")


def run(arguments: argparse.Namespace) -> None:
    out: Path = arguments.out
    out.mkdir(parents=True, exist_ok=True)
    timings: dict[str, float] = {}
    started = time.perf_counter()
    model = out / "model"
    if arguments.model is None:
        train = ["segment", "train", "--out", str(model), "--source", arguments.source]
        train += ["--clouds", str(arguments.clouds), "--recordings", str(arguments.recordings)]
        train += ["--epochs", str(arguments.epochs), "--width", str(arguments.width), "--seed", "0"]
        if arguments.tnets:
            train.append("--tnets")
        _run(train, timings, "train")
    else:
        model = arguments.model
    recordings = [VALIDATION] if arguments.validation_only else [VALIDATION, *HELD_OUT]
    only = None if arguments.only is None else {name.strip() for name in arguments.only.split(",")}
    if only is not None:
        # A share of the experiment, for running it in several processes side by side on a loaded machine.
        recordings = [recording for recording in recordings if recording[0] in only]
        arguments.skip_sweep = arguments.skip_sweep or "sweep" not in only
    for name, scene, seed in recordings:
        dataset = out / f"sim_{name}"
        if dataset.exists():
            shutil.rmtree(dataset)
        if scene in ("blocks-moved", "blocks-validation"):
            started_stage, cpu = time.perf_counter(), _cpu_s()
            _simulate_moved(dataset, frames=arguments.frames, seed=seed, validation=scene == "blocks-validation")
            timings[f"simulate_{name}"] = round(time.perf_counter() - started_stage, 1)
            timings[f"simulate_{name}_cpu"] = round(_cpu_s() - cpu, 1)
        else:
            simulate = ["simulate", str(dataset), "--frames", str(arguments.frames), "--seed", str(seed)]
            _run([*simulate, "--world", "realistic", "--scene", scene], timings, f"simulate_{name}")
        evaluate = ["segment", "evaluate", str(dataset), "--model", str(model)]
        evaluate += ["--calibration", str(dataset / "truth" / "calibration.toml"), "--out", str(out / f"eval_{name}")]
        _run(evaluate, timings, f"evaluate_{name}")
    if not (arguments.skip_sweep or arguments.validation_only):
        sweep = ["segment", "sweep", "--model", str(model), "--out", str(out / "sweep"), "--levels", arguments.levels]
        _run([*sweep, "--frames", str(arguments.sweep_frames), "--seed", str(arguments.sweep_seed)], timings, "sweep")
    timings["total"] = round(time.perf_counter() - started, 1)
    _summary(out, skip_sweep=arguments.skip_sweep or arguments.validation_only, recordings=recordings, model=model)
    timings["total_cpu"] = round(sum(v for k, v in timings.items() if k.endswith("_cpu")), 1)
    (out / "timings.json").write_text(json.dumps(timings, indent=2) + "\n", encoding="utf-8")
    print(json.dumps(timings, indent=2))


def _simulate_moved(dataset: Path, *, frames: int, seed: int, validation: bool = False) -> None:
    """``fls3d simulate DATASET --frames N --seed S --world realistic`` with the held-out moved layout (or, with
    ``validation``, the development recording's layout)."""
    from fls3d.io.calibration_file import write_calibration_toml
    from fls3d.io.native import write_native
    from fls3d.segment import simulated as layouts
    from fls3d.sim import BlockPlacement, BoxSpec, SceneConfig, SimConfig, simulate

    blocks = layouts.VALIDATION_BLOCKS if validation else layouts.HELD_OUT_BLOCKS
    pilings = layouts.VALIDATION_PILINGS if validation else layouts.HELD_OUT_PILINGS
    slabs = layouts.VALIDATION_SLABS if validation else layouts.HELD_OUT_SLABS
    scene = SceneConfig(
        blocks=tuple(BlockPlacement(*block) for block in blocks),
        kind="blocks",
        clutter_pilings=pilings,
        clutter_boxes=tuple(BoxSpec(*slab[:5], yaw=slab[5]) for slab in slabs),
    )
    data = simulate(SimConfig(seed=seed, frames=frames, world="realistic", scene=scene))
    assert data.truth is not None
    write_native(data, dataset)
    write_calibration_toml(dataset / "truth" / "calibration.toml", data.truth.calibration)


def _summary(out: Path, *, skip_sweep: bool, recordings: list[tuple[str, str, int]], model: Path) -> None:
    """The held-out table: Dice raw / SOR / FLS of PointNet, the baseline and all-object on every recording."""
    document = json.loads((model / "model.json").read_text(encoding="utf-8"))
    # The training source decides what the network has seen (paper IV.A clouds, realistic recordings, both), so
    # every table says which it is.
    rows = [
        f"Model {model}: trained on --source {document.get('source', '?')} ({document.get('clouds', 0)} synthetic "
        f"clouds, {document.get('recordings', 0)} simulated recordings), best epoch {document.get('best_epoch')}",
        "",
        "| recording | segmenter | Dice raw | Dice SOR | Dice SOR range-normalised | Dice FLS | raw < SOR < FLS | "
        "raw < SOR-range < FLS | FLS >= 0.85 |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    records = [
        (name, json.loads((out / f"eval_{name}" / "metrics.json").read_text())["scores"]) for name, _, _ in recordings
    ]
    if not skip_sweep:
        level = (
            json.loads((out / "sweep" / "levels" / "turbidity_1.json").read_text())
            if (out / "sweep" / "levels" / "turbidity_1.json").is_file()
            else None
        )
        if level is not None:
            records.append((f"sweep blocks {level['seed']} (turbidity 1)", level["scores"]))
    for name, scores in records:
        for segmenter, row in scores.items():
            raw, sor, fls = (row[i]["dice"] for i in ("raw", "sor", "fls"))
            ranged = row["sor_range"]["dice"] if "sor_range" in row else float("nan")
            rows.append(
                f"| {name} | {segmenter} | {raw:.3f} | {sor:.3f} | {ranged:.3f} | {fls:.3f} | "
                f"{'yes' if raw < sor < fls else 'NO'} | {'yes' if raw < ranged < fls else 'NO'} | "
                f"{'yes' if fls >= 0.85 else 'NO'} |"
            )
    cuts = [
        json.loads((out / f"eval_{name}" / "metrics.json").read_text()).get("decision_thresholds")
        for name, _, _ in recordings
    ]
    if cuts and cuts[0] is not None:
        # pointnet / pointnet-height cut each input at the validation split's choice, the -0.5 rows at 0.5.
        rows += ["", f"Decision thresholds: {json.dumps(cuts[0])}"]
    (out / "summary.md").write_text("\n".join(rows) + "\n", encoding="utf-8")
    print("\n".join(rows))


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--model", type=Path, default=None, help="evaluate this model instead of training one")
    parser.add_argument("--source", default="simulated", choices=("synthetic", "simulated", "both"))
    parser.add_argument("--clouds", type=int, default=300, help="synthetic (paper IV.A) training clouds")
    parser.add_argument("--recordings", type=int, default=40, help="simulated training recordings")
    parser.add_argument("--epochs", type=int, default=10, help="session 6 stopped at its best epoch, 10 of 12")
    parser.add_argument("--width", type=float, default=1.0)
    parser.add_argument("--tnets", action="store_true")
    parser.add_argument("--frames", type=int, default=20, help="clouds per held-out recording")
    parser.add_argument("--sweep-seed", type=int, default=1400)
    parser.add_argument("--levels", default="0,0.5,1,2,3")
    parser.add_argument("--sweep-frames", type=int, default=10)
    parser.add_argument("--skip-sweep", action="store_true")
    parser.add_argument(
        "--only",
        default=None,
        help="comma-separated recording names (blocks_801, ...) and/or 'sweep': run only those (with --model)",
    )
    parser.add_argument(
        "--validation-only", action="store_true", help="development: the validation recording only (no held-out set)"
    )
    return parser.parse_args()


if __name__ == "__main__":
    run(parse())
