"""``fls3d calibrate --model rigid6`` on a pitched recording whose 4-parameter calibration fails, and the full
model's verdict (:func:`fls3d.calib.rigid6.rigid6_verdict`) that its exit code follows."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fls3d.calib.rigid6 import Observability, Recovery, Rigid6Result, rigid6_verdict
from fls3d.cli.app import main
from fls3d.geometry import RIGID6_NAMES, FanGeometry, MountPose, Rigid6
from fls3d.io.native import write_native
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mounts import random_mount, true_model, varied_height_boxes

PITCHED_CASE = 15
"""``benchmarks/accuracy_rigid6.py``'s case 15: the FLS 10 deg nose down and 12 cm lower than the 3D sonar; its
4-parameter calibration fails (27 px off on 8 frames) and the aperture search finds the pitch."""


def _pitched_recording(folder: Path) -> tuple[Path, Rigid6]:
    rng = np.random.default_rng([PITCHED_CASE, 13])
    mount = random_mount(rng)
    assert mount.pitch < math.radians(-9.0)
    config = SimConfig(
        seed=PITCHED_CASE,
        frames=4,
        geometry_mode="physical",
        world="realistic",
        fan=FanGeometry(height=300, n_beams=256),  # a small fan keeps the run short
    )
    config = dataclasses.replace(
        config,
        rig=dataclasses.replace(config.rig, mount=mount),
        scene=dataclasses.replace(config.scene, extra_boxes=varied_height_boxes(rng)),
    )
    data = simulate(config)
    assert data.truth is not None
    return write_native(data, folder / "pitched"), true_model(data.truth)


def test_calibrate_rigid6_on_a_pitched_recording_fails_honestly_and_says_what_it_held_or_recovered(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    dataset, truth = _pitched_recording(tmp_path)
    out = tmp_path / "cal"
    code = main(["calibrate", str(dataset), "--out", str(out), "--model", "rigid6", "--overlays", "0"])
    printed = " ".join(capsys.readouterr().err.split())
    document = json.loads((out / "calibration.json").read_text())
    rigid6 = document["rigid6"]
    verdict = rigid6["verdict"]
    # The 4-parameter result fails on this mount, and so does the full model: a recovered start is a candidate,
    # never an answer (rigid6_verdict); the exit code follows.
    assert document["verdict"]["status"] == "fail"
    assert verdict["status"] == "fail"
    assert code == 1
    assert "full-model (rigid6) verdict: FAIL" in printed
    # The aperture search sees the FLS looking down, and the recovery ran from it.
    search = rigid6["aperture_search"]
    assert search["found"] is True
    assert search["pitch"] <= math.radians(-8.0)
    recovery = rigid6["recovery"]
    assert recovery is not None
    # Measured on this recording: the recovered start is best on 3 of its 4 frames, under the 80 % a pass needs,
    # so nothing of the full pose may be estimated (a passed recovery's CANDIDATE path: the verdict test below).
    assert (recovery["status"], recovery["frame_wins"], recovery["n_frames"]) == ("warn", 3, 4)
    assert "3 of 4 frames" in printed
    pose = document["pose"]
    assert rigid6["held"] == list(RIGID6_NAMES)
    assert not any(document["observable"].values())
    assert "nothing of the full pose is estimated" in printed
    assert pose == {key: rigid6["start"][key] for key in pose}  # held at the 4-parameter start
    assert rigid6["held_source"].startswith("4-parameter result did not pass its checks (fail)")
    assert printed.count("HELD") >= len(RIGID6_NAMES)  # the table marks every row held
    assert abs(search["pitch"] - truth.pose.pitch) < math.radians(6.0)
    assert verdict["reasons"]


def _result(observable: bool, recovery_status: str | None) -> Rigid6Result:
    model = Rigid6(pose=MountPose(y=0.1))
    seen = np.array([True, True, False, False, False, True, True, True]) if observable else np.zeros(8, dtype=bool)
    recovery = (
        Recovery(
            start=model,
            loss=-1.0,
            rival=None,
            rival_loss=-0.5,
            frame_wins=5 if recovery_status == "pass" else 2,
            n_frames=5,
            status=recovery_status,
            n_candidates=10,
            seconds=0.1,
        )
        if recovery_status is not None
        else None
    )
    return Rigid6Result(
        model=model,
        start=model,
        observability=Observability(sigma=np.full(8, 0.01), observable=seen, n_points=100),
        held_source="0",
        loss_start=0.0,
        loss=0.0,
        n_frames=5,
        n_evaluations=1,
        seconds=0.0,
        recovery=recovery,
    )


def test_the_full_model_verdict_follows_the_four_parameter_one_and_a_recovery_stays_a_candidate() -> None:
    passed = rigid6_verdict("pass", _result(True, None))
    assert passed.status == "pass"
    assert "z, roll, pitch" in passed.reasons[0]
    recovered = rigid6_verdict("fail", _result(True, "pass"))
    assert recovered.status == "fail"  # a candidate: the 4-parameter checks ran on the failed theta
    assert "CANDIDATE" in recovered.reasons[0]
    assert "5 of 5 frames" in recovered.reasons[0]
    assert rigid6_verdict("fail", _result(False, "warn")).status == "fail"
    assert "2 of 5 frames" in rigid6_verdict("fail", _result(False, "fail")).reasons[0]
    assert rigid6_verdict("warn", _result(False, None)).status == "warn"
    assert rigid6_verdict("fail", _result(False, None)).to_dict()["status"] == "fail"
    with pytest.raises(Exception, match="pass, warn or fail"):
        rigid6_verdict("maybe", _result(True, None))
