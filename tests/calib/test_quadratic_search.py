"""The quadratic-model per-frame search (``OptimizerSettings(search="quadratic")``, issue 8 item 6)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from fls3d.calib import CalibrationSettings, LossWeights, build_frame_context
from fls3d.calib.errors import CalibrationError
from fls3d.calib.optimize import _DESIGN, _quadratic_features, optimize_frame, quadratic_search
from fls3d.calib.settings import OptimizerSettings
from fls3d.geometry import FanGeometry
from fls3d.sim import SimConfig, simulate

MI_ONLY = LossWeights(("mi",), np.ones(1), np.array([0.05]), np.full(1, np.nan), n_samples=0)


def test_the_design_determines_a_full_quadratic() -> None:
    assert _DESIGN.shape == (20, 4)
    assert np.linalg.matrix_rank(_quadratic_features(_DESIGN)) == 15


def _bowl(minimum: np.ndarray, ripple: float) -> tuple[np.ndarray, object]:
    rng = np.random.default_rng(5)
    root = rng.normal(size=(4, 4))
    hessian = root @ root.T + 4 * np.eye(4)

    def loss(z: np.ndarray) -> float:
        offset = z - minimum
        return float(offset @ hessian @ offset + ripple * np.sin(40.0 * z).sum())

    return hessian, loss


def test_an_exact_quadratic_is_solved_in_one_round() -> None:
    minimum = np.array([0.7, -0.4, 1.1, 0.2])
    _, loss = _bowl(minimum, 0.0)
    start = np.zeros(4)
    z, value = quadratic_search(loss, start, loss(start), step_px=1.5, rounds=1, box_px=4.0)  # type: ignore[arg-type]
    np.testing.assert_allclose(z, minimum, atol=1e-9)
    assert value == pytest.approx(0.0, abs=1e-12)


def test_ripples_finer_than_the_step_do_not_stop_it() -> None:
    # a ripple of 0.1 loss units every 0.16 px: a local search stops on the first one; the model averages them
    minimum = np.array([1.2, -0.9, 0.5, -0.3])
    _, loss = _bowl(minimum, 0.1)
    start = np.zeros(4)
    z, _ = quadratic_search(loss, start, loss(start), step_px=2.5, rounds=2, box_px=4.0)  # type: ignore[arg-type]
    assert np.max(np.abs(z - minimum)) < 0.3


def test_the_box_holds() -> None:
    _, loss = _bowl(np.array([9.0, 0.0, 0.0, 0.0]), 0.0)
    start = np.zeros(4)
    z, _ = quadratic_search(loss, start, loss(start), step_px=2.5, rounds=3, box_px=4.0)  # type: ignore[arg-type]
    assert np.max(np.abs(z)) <= 4.0


def test_on_a_frame_it_ends_as_near_the_truth_as_powell_in_60_percent_of_the_evaluations() -> None:
    data = simulate(SimConfig(frames=2, seed=1, fan=FanGeometry(height=300)))
    assert data.truth is not None
    truth = data.truth.calibration.as_array()
    start = truth + np.array([0.01, 0.005, 0.005, -0.005])
    powell = OptimizerSettings()
    quadratic = dataclasses.replace(powell, search="quadratic", quadratic_step_px=2.5)
    for frame in data.frames():
        context = build_frame_context(
            frame.ping.image, frame.cloud.points, data.fan, CalibrationSettings(), index=frame.index
        )
        basis = context.search_basis()
        by_powell = optimize_frame(context, start, MI_ONLY, powell)
        by_model = optimize_frame(context, start, MI_ONLY, quadratic)
        assert by_model.n_evaluations <= 42 < by_powell.n_evaluations
        # measured on seeds 0 and 1 (2 frames each): every parameter within 1.73 px units of the truth (Powell:
        # 1.59; on this seed 0.51 against Powell's 1.59), the loss 2.1-3.4 % above Powell's, which finds a
        # deeper sub-pixel ripple farther from the truth (the model averages the ripples)
        assert np.max(np.abs(np.linalg.solve(basis, by_model.theta - truth))) < 2.0
        assert by_model.loss <= by_powell.loss + 0.05 * abs(by_powell.loss)
        assert by_model.loss < by_model.loss_start


def test_bad_rounds_are_refused() -> None:
    with pytest.raises(CalibrationError, match="quadratic_rounds"):
        OptimizerSettings(search="quadratic", quadratic_rounds=0)
