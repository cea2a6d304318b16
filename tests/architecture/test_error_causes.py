"""Errors keep their cause: the one-line message for the user, the original exception for the maintainer."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from fls3d.calib import CalibrationError, CalibrationSettings, build_frame_context, loss_spec
from fls3d.data import DatasetError, parse_frame_slice
from fls3d.geometry import Calibration, FanGeometry, GeometryError


def test_a_bad_toml_file_keeps_the_parser_error() -> None:
    with pytest.raises(GeometryError, match="not valid TOML") as raised:
        Calibration.from_toml("[calibration_params\n", source="x.toml")
    assert isinstance(raised.value.__cause__, tomllib.TOMLDecodeError)
    assert "\n" not in str(raised.value)


def test_a_bad_frame_slice_and_an_unknown_loss_keep_theirs() -> None:
    with pytest.raises(DatasetError, match="is not an integer") as raised:
        parse_frame_slice("1:x")
    assert isinstance(raised.value.__cause__, ValueError)
    with pytest.raises(CalibrationError, match="unknown loss") as unknown:
        loss_spec("nope")
    assert isinstance(unknown.value.__cause__, KeyError)


def test_a_malformed_frame_keeps_the_feature_error() -> None:
    fan = FanGeometry(height=100)
    with pytest.raises(CalibrationError, match="frame 3") as raised:
        build_frame_context(np.zeros((5, 5, 5), dtype=np.uint8), np.zeros((20, 3)), fan, CalibrationSettings(), index=3)
    assert raised.value.__cause__ is not None
