"""The full-model stage: observability from the Fisher information, held parameters, refinement, the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from fls3d.calib import CalibrationError, CalibrationResult, CalibrationSettings, LossWeights
from fls3d.calib.rigid6 import (
    HELD_AT_ZERO_UNCERTAINTY,
    Rigid6Frame,
    Rigid6Settings,
    observability,
    refine_rigid6,
    rigid6_frames,
    rigid6_loss,
    rigid6_start,
)
from fls3d.calib.rigid6_stage import TAPE_UNCERTAINTY, held_uncertainty
from fls3d.cli.app import main
from fls3d.data import Dataset
from fls3d.geometry import RIGID6_NAMES, TAPE_ANGLE_ACCURACY, TAPE_LENGTH_ACCURACY, MountPose, Rigid6
from fls3d.io.calibration_file import read_calibration
from fls3d.io.export import EXPORT_TARGETS, export_calibration, parse_export
from fls3d.sim import SimConfig, simulate
from fls3d.sim.mounts import true_model

MOUNT = MountPose(x=0.05, y=-0.25, z=0.15, roll=math.radians(2.0), pitch=math.radians(6.0), yaw=math.radians(3.0))
APERTURE = 1.5 * math.radians(20.0) / 2
MI = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)


@pytest.fixture(scope="module")
def scene() -> tuple[list[Rigid6Frame], Rigid6]:
    config = SimConfig(frames=3, seed=2, geometry_mode="physical", world="clean")
    config = dataclasses.replace(config, rig=dataclasses.replace(config.rig, mount=MOUNT))
    data = simulate(config)
    assert data.truth is not None
    frames, _ = rigid6_frames(data.frames(), data.fan, CalibrationSettings(), count=3)
    return frames, true_model(data.truth)


def test_the_blocks_show_the_in_plane_parameters_and_hide_roll_and_pitch(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    frames, truth = scene
    seen = observability(frames, truth.as_array(), aperture=APERTURE)
    flags = dict(zip(RIGID6_NAMES, seen.observable.tolist(), strict=True))
    assert all(flags[name] for name in ("y", "yaw", "s_r", "s_alpha"))
    # Pitch moves a pixel only through the points' small elevations: far beyond 2 degrees at 0.5 px.
    assert not flags["pitch"]
    assert seen.sigma[RIGID6_NAMES.index("pitch")] > math.radians(2.0)
    assert seen.n_points > 100


def test_points_in_the_fls_plane_show_nothing_of_height_roll_and_pitch(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    frames, truth = scene
    fan = frames[0].context.fan
    # Points at zero elevation: slant range and azimuth do not change to first order with z, roll or pitch.
    ranges, bearings = np.meshgrid(np.linspace(1.5, 4.5, 20), np.linspace(-0.6, 0.6, 20))
    u, v = fan.polar_to_pixel(ranges.ravel(), bearings.ravel())
    plane = truth.unproject(u, v, 0.0, fan)
    seen = observability([dataclasses.replace(frames[0], points=plane)], truth.as_array(), aperture=APERTURE)
    flags = dict(zip(RIGID6_NAMES, seen.observable.tolist(), strict=True))
    assert [name for name, flag in flags.items() if not flag] == ["z", "roll", "pitch"]


def test_refinement_moves_seen_parameters_towards_the_truth_and_keeps_held_ones(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    frames, truth = scene
    start_pose = dataclasses.replace(truth.pose, y=truth.pose.y + 0.04, z=0.0, roll=0.0, pitch=0.0)
    start = Rigid6(start_pose, truth.s_r, truth.s_alpha)
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    result = refine_rigid6(frames, start, weights, settings=Rigid6Settings(max_evals=150))
    assert result.loss <= result.loss_start
    assert abs(result.model.pose.y - truth.pose.y) < 0.5 * abs(start.pose.y - truth.pose.y)
    for name in result.held:
        assert getattr(result.model.pose, name) == getattr(start.pose, name)
    assert {"z", "roll", "pitch"} >= set(result.held) - {"x"}
    document = result.to_dict()
    assert document["model"] == "rigid6"
    assert set(document["observable"]) == set(RIGID6_NAMES)
    assert rigid6_loss(frames[0], result.model.as_array(), weights, aperture=APERTURE) < 0


def test_the_start_without_a_mount_is_theta_in_the_plane() -> None:
    from fls3d.geometry import Calibration, rigid6_from_theta

    theta = Calibration(0.2, 0.05, 1.01, 0.99)
    assert rigid6_start(theta) == rigid6_from_theta(theta)
    measured = MountPose(x=0.1, z=0.2)
    assert rigid6_start(theta, measured).pose == measured


@pytest.mark.parametrize("fmt", sorted(EXPORT_TARGETS))
def test_export_of_a_full_model_round_trips(fmt: str) -> None:
    from fls3d.geometry import calibration_from_rigid6, frd_to_flu

    calibration = calibration_from_rigid6(Rigid6(MOUNT, 1.02, 0.97), held=("roll", "pitch"))
    text = export_calibration(calibration, fmt)
    assert "HELD" in text
    assert "roll, pitch" in text
    back = parse_export(text, fmt)
    pose = MountPose.from_sonar3d_to_fls(frd_to_flu(back.matrix))
    np.testing.assert_allclose(pose.as_array(), MOUNT.as_array(), atol=1e-9)
    assert back.radius_scale == pytest.approx(1.02)


def test_calibrate_model_rigid6_writes_the_full_pose(tmp_path: Path) -> None:
    data = tmp_path / "physical"
    mount = "0.05,-0.25,0.15,2,6,3"
    assert (
        main(
            [
                "simulate",
                str(data),
                "-n",
                "2",
                "--seed",
                "4",
                "--geometry",
                "physical",
                "--mount",
                mount,
                "--world",
                "clean",
            ]
        )
        == 0
    )
    out = tmp_path / "cal"
    args = ["calibrate", str(data), "--out", str(out), "--model", "rigid6", "--overlays", "0"]
    # Two frames of a slow drift: the negative control may rightly fail the verdict (exit 1); the full pose is
    # written either way, and the exit code follows the verdict.
    code = main([*args, "--mount", "0.0,-0.15,0,-6"])
    document = json.loads((out / "calibration.json").read_text())
    assert code == (1 if document["verdict"]["status"] == "fail" else 0)
    assert document["model"] == "rigid6"
    assert set(document["pose"]) == {"x", "y", "z", "roll", "pitch", "yaw"}
    assert set(document["observable"]) == set(RIGID6_NAMES)
    assert "measured (--mount 0.0,-0.15,0,-6)" in document["rigid6"]["held_source"]
    calibration = read_calibration(out / "calibration.json")
    assert calibration.model == "rigid6"
    assert set(calibration.held) == set(document["rigid6"]["held"])
    toml_calibration = read_calibration(out / "calibration.toml")
    assert toml_calibration.pose == calibration.pose
    export = tmp_path / "tf.json"
    assert main(["export", str(out / "calibration.json"), "--to", "json", "--out", str(export)]) == 0
    assert "ESTIMATED" in export.read_text()


def test_a_noisy_alignment_reads_the_information_coarser_and_holds_more(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    from fls3d.calib.rigid6 import alignment_resolution_px

    frames, truth = scene
    assert alignment_resolution_px(np.zeros(4), frames) == 0.5
    per_frame = alignment_resolution_px(np.array([0.03, 0.01, 0.01, 0.01]), frames[:1])
    assert per_frame > 3.0  # 3 cm of lateral disagreement alone is 4 px at 133 px/m
    # The joint loss of n frames averages their disagreement down by sqrt(n).
    joint = alignment_resolution_px(np.array([0.03, 0.01, 0.01, 0.01]), frames)
    assert len(frames) > 1
    assert joint < per_frame
    noisy = alignment_resolution_px(np.array([0.03, 0.01, 0.01, 0.01]) * np.sqrt(len(frames)), frames)
    assert noisy > 3.0
    sharp = observability(frames, truth.as_array(), aperture=APERTURE, resolution_px=0.5)
    coarse = observability(frames, truth.as_array(), aperture=APERTURE, resolution_px=noisy)
    assert coarse.observable.sum() < sharp.observable.sum()
    assert not (coarse.observable & ~sharp.observable).any()


def test_a_failed_start_holds_everything(scene: tuple[list[Rigid6Frame], Rigid6]) -> None:
    frames, truth = scene
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    result = refine_rigid6(frames, truth, weights, estimate=False)
    assert result.held == RIGID6_NAMES
    assert result.model == truth
    assert result.n_evaluations == 1


def test_a_matched_start_draws_the_points_where_theta_does_and_keeps_the_measured_mount(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    from fls3d.calib.rigid6 import matched_start
    from fls3d.geometry import fit_theta, project_points, rigid6_from_theta

    frames, truth = scene
    fan = frames[0].context.fan
    points = np.concatenate([frame.points for frame in frames])
    theta, _ = fit_theta(truth, points, fan)  # the best paper model: its scales absorb height and pitch
    algebraic = rigid6_from_theta(theta, truth.pose)  # the true mount measured exactly
    matched = matched_start(frames, theta, algebraic)
    for name in ("x", "z", "roll", "pitch"):
        assert getattr(matched.pose, name) == getattr(truth.pose, name)
    imaged = truth.project(points, fan, aperture=APERTURE).inside

    def rms_to_truth(model: Rigid6) -> float:
        ours, true = model.project(points[imaged], fan), truth.project(points[imaged], fan)
        return float(np.sqrt(np.mean((ours.u - true.u) ** 2 + (ours.v - true.v) ** 2)))

    paper = project_points(points[imaged], theta, fan)
    true = truth.project(points[imaged], fan)
    floor = float(np.sqrt(np.mean((paper.u - true.u) ** 2 + (paper.v - true.v) ** 2)))
    assert rms_to_truth(matched) < rms_to_truth(algebraic)
    assert rms_to_truth(matched) <= floor + 0.1  # no worse than theta itself


def test_beam_weights_of_one_leave_the_loss_unchanged_and_weights_change_it(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    frames, truth = scene
    weights = LossWeights(("mi",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    frame = frames[0]
    params = truth.as_array()
    plain = rigid6_loss(frame, params, weights, aperture=APERTURE)
    ones = dataclasses.replace(frame, weights=np.ones(frame.points.shape[0]))
    assert rigid6_loss(ones, params, weights, aperture=APERTURE) == plain
    halves = dataclasses.replace(frame, weights=np.linspace(0.1, 1.0, frame.points.shape[0]))
    assert rigid6_loss(halves, params, weights, aperture=APERTURE) != plain


def test_held_sensitivity_predicts_how_far_a_wrong_held_height_moves_the_fitted_parameters(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    from scipy.optimize import least_squares

    from fls3d.calib.rigid6 import held_sensitivity
    from fls3d.geometry import project_rigid6

    frames, truth = scene
    fan = frames[0].context.fan
    params = truth.as_array()
    observable = np.array([name not in ("z", "roll", "pitch") for name in RIGID6_NAMES])
    sensitivity = held_sensitivity(frames, params, observable, aperture=APERTURE)
    assert np.all(sensitivity[~observable] == 0)
    assert np.all(sensitivity[:, observable] == 0)
    points = np.concatenate([frame.points for frame in frames])
    points = points[truth.project(points, fan, aperture=APERTURE).inside]
    target_u, target_v, *_ = project_rigid6(points, params, fan)
    free = np.flatnonzero(observable)
    wrong = params.copy()
    z = RIGID6_NAMES.index("z")
    wrong[z] += 0.02  # the height held 2 cm off

    def residuals(values: np.ndarray) -> np.ndarray:
        candidate = wrong.copy()
        candidate[free] = values
        u, v, *_ = project_rigid6(points, candidate, fan)
        return np.concatenate([u - target_u, v - target_v])

    fitted = least_squares(residuals, params[free], x_scale=0.01).x
    shift = fitted - params[free]
    predicted = sensitivity[free, z] * 0.02
    assert np.abs(predicted).max() > 1e-4  # the height does move something
    np.testing.assert_allclose(shift, predicted, rtol=0.25, atol=2e-4)


def test_a_measured_mount_holds_its_parts_at_its_own_accuracy_and_the_rest_at_the_mount_spread() -> None:
    spread = held_uncertainty(None)
    assert spread == HELD_AT_ZERO_UNCERTAINTY
    tape = held_uncertainty(TAPE_UNCERTAINTY)
    surveyed = held_uncertainty((0.002, math.radians(0.1)))
    for index, name in enumerate(RIGID6_NAMES):
        if name in ("x", "z"):
            assert (tape[index], surveyed[index]) == (TAPE_LENGTH_ACCURACY, 0.002)
        elif name in ("roll", "pitch"):
            assert tape[index] == TAPE_ANGLE_ACCURACY
            assert surveyed[index] == pytest.approx(math.radians(0.1))
        else:  # what a tape cannot measure keeps the spread it is held with at 0
            assert tape[index] == surveyed[index] == spread[index]
    with pytest.raises(CalibrationError, match="positive"):
        held_uncertainty((0.0, 0.01))


def test_calibrate_refuses_a_mount_accuracy_without_a_mount_or_that_is_not_two_numbers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    base = ["calibrate", str(tmp_path / "absent"), "--out", str(tmp_path / "cal"), "--model", "rigid6"]
    for extra, says in (
        (["--mount-accuracy", "0.01,0.5"], "give --mount too"),
        (["--mount", "0,0,0,0", "--mount-accuracy", "0.01"], "two numbers"),
        (["--mount", "0,0,0,0", "--mount-accuracy", "0.01,-1"], "positive and finite"),
    ):
        assert main([*base, *extra]) == 2
        printed = " ".join(capsys.readouterr().err.split())
        assert says in printed  # refused before the (absent) dataset is read
    assert not (tmp_path / "cal").exists()


def _passing_result(data: Dataset) -> CalibrationResult:
    """A 4-parameter result that passed its checks: the truth's best 4-parameter theta, a small per-frame spread."""
    from fls3d.calib.coarse import CoarseResult
    from fls3d.calib.verdict import Verdict

    assert data.truth is not None
    theta = data.truth.calibration
    return CalibrationResult(
        calibration=theta,
        start=theta,
        spread=np.array([0.002, 0.001, 0.002, 0.002]),
        interval95=np.zeros((4, 2)),
        frames=(),
        frames_total=len(data.pings),
        time_offset_s=0.0,
        time_offset=None,
        coarse=CoarseResult(theta=theta.as_array(), score=0.0, start_score=0.0, n_grid=0, n_frames=0),
        weights=MI,
        loss_start=0.0,
        loss_final=0.0,
        n_held_out=0,
        warnings=(),
        settings=CalibrationSettings(),
        key="test",
        verdict=Verdict("pass", ()),
    )


def test_a_larger_mount_accuracy_widens_the_estimated_intervals_through_calibrates_stage() -> None:
    # calibrate --mount ... --mount-accuracy m,deg after a passing 4-parameter run: the CLI's own stage hook.
    from fls3d.cli.calibrate import _rigid6_stage

    config = SimConfig(frames=3, seed=2, geometry_mode="physical", world="clean")
    data = simulate(dataclasses.replace(config, rig=dataclasses.replace(config.rig, mount=MOUNT)))
    result = _passing_result(data)
    runs = {
        accuracy: _rigid6_stage(data, result, "0.0,-0.15,0,-6", None, (accuracy[0], math.radians(accuracy[1])))
        for accuracy in ((0.002, 0.1), (0.2, 12.0))
    }
    surveyed, guessed = runs[(0.002, 0.1)], runs[(0.2, 12.0)]
    assert surveyed.verdict is not None
    assert surveyed.verdict.status == "pass"
    assert np.array_equal(surveyed.model.as_array(), guessed.model.as_array())  # the accuracy moves no estimate
    seen = surveyed.observability.observable
    assert seen.any()
    assert np.array_equal(seen, guessed.observability.observable)
    assert {"z", "pitch"} <= set(surveyed.held)
    assert np.all(guessed.interval[seen] >= surveyed.interval[seen])
    assert np.max(guessed.interval[seen] / surveyed.interval[seen]) > 1.5
    # and by exactly what the held values carry in: hypot(sigma, |S u|) with u the given accuracy on x, z, roll, pitch
    for run, accuracy in ((surveyed, (0.002, 0.1)), (guessed, (0.2, 12.0))):
        assert run.held_uncertainty is not None
        assert run.held_sensitivity is not None
        u = np.asarray(held_uncertainty((accuracy[0], math.radians(accuracy[1]))))
        np.testing.assert_allclose(run.held_uncertainty, u)
        absorbed = np.sqrt(((run.held_sensitivity * u[None, :]) ** 2).sum(axis=1))
        np.testing.assert_allclose(run.interval[seen], np.hypot(run.observability.sigma, absorbed)[seen])


def test_the_parabolic_search_finds_a_bowls_minimum_in_few_evaluations_and_never_returns_a_worse_point() -> None:
    from fls3d.calib.rigid6 import _parabolic_search

    settings = Rigid6Settings()
    box = np.full(5, settings.box_px)
    centre = np.array([3.1, -1.7, 0.4, 6.5, -0.2])  # whitened pixels: one axis beyond a first probe's reach
    calls = []

    def bowl(z: np.ndarray) -> float:
        calls.append(z.copy())
        return float(np.sum((np.array([1.0, 0.7, 1.3, 1.0, 0.9]) * (z - centre)) ** 2))

    start = bowl(np.zeros(5))
    z, value = _parabolic_search(bowl, 5, box, start, settings)
    assert np.abs(z - centre).max() < 0.2
    assert value == pytest.approx(bowl(z))
    assert value < 1e-2
    assert len(calls) - 2 <= 80  # the start and the check above aside
    # A loss that is noise around a flat floor: whatever is kept scores no worse than the start.
    rng = np.random.default_rng(5)
    z, value = _parabolic_search(lambda z: float(rng.normal()), 5, box, 0.0, settings)
    assert value <= 0.0
    assert np.all(np.abs(z) <= box)
    with pytest.raises(CalibrationError, match="search"):
        Rigid6Settings(search="newton")
    with pytest.raises(CalibrationError, match="min_step_px"):
        Rigid6Settings(step_px=0.5, min_step_px=1.0)


def test_the_stage_scores_the_objective_and_the_point_stride_it_is_given(
    scene: tuple[list[Rigid6Frame], Rigid6],
) -> None:
    from fls3d.calib.rigid6 import _imaged

    frames, truth = scene
    start = truth
    params = start.as_array()
    psf = LossWeights(("mi_psf",), np.ones(1), np.ones(1), np.full(1, np.nan), n_samples=0)
    imaged = [dataclasses.replace(frame, points=frame.points[_imaged(frame, params, APERTURE)[2]]) for frame in frames]

    def stage(**fields: object) -> float:
        settings = dataclasses.replace(Rigid6Settings(), **fields)  # type: ignore[arg-type]
        return refine_rigid6(frames, start, MI, settings=settings, estimate=False).loss_start

    plain = stage()
    assert plain == pytest.approx(np.mean([rigid6_loss(f, params, MI, aperture=math.inf) for f in imaged]))
    # the stage's own objective, not the 4-parameter run's weights
    with_tail = stage(objective="mi_psf")
    assert with_tail == pytest.approx(np.mean([rigid6_loss(f, params, psf, aperture=math.inf) for f in imaged]))
    assert with_tail != pytest.approx(plain)
    # every second point of each frame's imaged points
    halved = [dataclasses.replace(f, points=f.points[::2]) for f in imaged]
    strided = stage(point_stride=2)
    assert strided == pytest.approx(np.mean([rigid6_loss(f, params, MI, aperture=math.inf) for f in halved]))
    assert strided != pytest.approx(plain)
    with pytest.raises(CalibrationError, match="unknown loss"):
        Rigid6Settings(objective="mutual")
    with pytest.raises(CalibrationError, match="point_stride"):
        Rigid6Settings(point_stride=0)


def test_the_quadratic_surface_finds_a_rough_bowls_centre_where_the_line_search_stops_in_a_dimple() -> None:
    from fls3d.calib.rigid6 import _minimise

    centre = np.array([1.3, -0.9, 0.6, 0.8, -0.5])  # whitened pixels
    widths = np.array([0.5, 0.4, 0.6, 0.45, 0.55])

    def rough(z: np.ndarray) -> float:  # a smooth basin with dimples deeper than its own curvature
        return float(np.sum((widths * (z - centre)) ** 2) + 0.02 * np.sum(np.cos(7.0 * z)))

    box = np.full(5, 12.0)
    start = rough(np.zeros(5))
    line_only, _ = _minimise(rough, 5, box, start, Rigid6Settings())
    surface, value = _minimise(rough, 5, box, start, Rigid6Settings(surface_samples=60, surface_radius_px=1.5))
    assert np.abs(line_only - centre).max() > 0.2
    assert np.abs(surface - centre).max() < 0.1
    assert value == pytest.approx(rough(surface))
    assert value <= start
    # fewer samples than the quadratic's 21 coefficients: the line search's result, untouched
    few, _ = _minimise(rough, 5, box, start, Rigid6Settings(surface_samples=20))
    assert np.array_equal(few, line_only)
    # on noise: whatever is kept scores no worse than the start
    rng = np.random.default_rng(5)
    _, value = _minimise(lambda z: float(rng.normal()), 5, box, 0.0, Rigid6Settings(surface_samples=60))
    assert value <= 0.0
    with pytest.raises(CalibrationError, match="surface_samples"):
        Rigid6Settings(surface_samples=-1)
