"""Simulator settings: JSON round trip, validation with precise errors, and the random theta."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np
import pytest

from fls3d.geometry import Calibration, FanGeometry
from fls3d.sim import (
    BlockPlacement,
    BoxSpec,
    FlsSettings,
    SceneConfig,
    SimConfig,
    SimulationError,
    Sonar3DSettings,
    TimingConfig,
    TrajectoryConfig,
    random_theta,
)


def test_default_config_round_trips_through_json() -> None:
    config = SimConfig()
    text = json.dumps(config.to_dict())
    assert SimConfig.from_dict(json.loads(text)) == config


def test_custom_config_round_trips_through_json() -> None:
    config = SimConfig(
        seed=11,
        frames=3,
        turbidity=2.5,
        theta=Calibration(0.1, 0.05, 0.95, 1.07),
        time_offset_s=-0.12,
        geometry_mode="physical",
        fan=FanGeometry(height=300, range_max=5.0, n_beams=256),
        scene=SceneConfig(
            blocks=(BlockPlacement(2.0, 0.1, 0.3),),
            extra_boxes=(BoxSpec(x=3.0, y=1.0, length=1, width=1, height=0.5),),
            debris=3,
        ),
        trajectory=TrajectoryConfig.static(),
        cloud=Sonar3DSettings(subrays=1, clutter_offset_m=(0.1, 0.2)),
    )
    restored = SimConfig.from_dict(json.loads(json.dumps(config.to_dict())))
    assert restored == config
    assert restored.fan.w == config.fan.w


def test_missing_keys_take_defaults() -> None:
    assert SimConfig.from_dict({"seed": 4, "fls": {"speckle": 0.5}}) == SimConfig(seed=4, fls=FlsSettings(speckle=0.5))


@pytest.mark.parametrize(
    ("data", "fragment"),
    [
        ({"frames": 0}, "frames"),
        ({"turbidity": -1.0}, "turbidity"),
        ({"geometry_mode": "cartoon"}, "geometry_mode"),
        ({"seed": 1.5}, "seed"),
        ({"colour": "red"}, "unknown setting"),
        ({"fls": {"beams": 3}}, "unknown setting"),
        ({"cloud": {"dropout_fraction": 1.5}}, "dropout_fraction"),
        ({"theta": {"dy": 0.0, "psi": 0.0, "s_r": -1.0, "s_alpha": 1.0}}, "scales"),
        ({"scene": {"block_size": [0.4, 0.2]}}, "block_size"),
        ({"rig": {"altitude": "high"}}, "altitude"),
        ({"scene": {"debris": -1}}, "debris"),
        ({"scene": {"debris": 2.5}}, "debris"),
    ],
)
def test_bad_settings_raise_simulation_error(data: dict[str, Any], fragment: str) -> None:
    with pytest.raises(SimulationError, match=fragment):
        SimConfig.from_dict(data)


def test_constructor_validates_too() -> None:
    with pytest.raises(SimulationError, match="corner_block"):
        SimConfig(scene=SceneConfig(blocks=(BlockPlacement(2.0, 0.0),)), corner_block=2)
    with pytest.raises(SimulationError, match="range_m"):
        BlockPlacement(-1.0, 0.0)


def test_random_theta_stays_in_bounds_and_follows_the_seed() -> None:
    thetas = [random_theta(np.random.default_rng(seed), dy_max=0.3, psi_max=0.1) for seed in range(200)]
    values = np.array([t.as_array() for t in thetas])
    assert np.all(np.abs(values[:, 0]) <= 0.3)
    assert np.all(np.abs(values[:, 1]) <= 0.1)
    assert np.all((values[:, 2:] >= 0.9) & (values[:, 2:] <= 1.1))
    assert values[:, 0].std() > 0.1  # spread over the interval, not stuck
    assert random_theta(np.random.default_rng(3)) == random_theta(np.random.default_rng(3))
    with pytest.raises(SimulationError):
        random_theta(np.random.default_rng(0), psi_max=math.pi)


def test_pings_cover_the_cloud_period() -> None:
    assert SimConfig(frames=7).n_pings == 14
    config = SimConfig(frames=7, timing=TimingConfig(fls_rate_hz=15.0, sonar3d_rate_hz=5.0))
    assert config.n_pings == 21
