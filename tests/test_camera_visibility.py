# SPDX-License-Identifier: Apache-2.0
"""Robots perceive each other only through depth: the policy camera must show another Go2 ahead."""

import math

import newton
import numpy as np
import pytest

from warpswarm.camera import POLICY_CAMERA, CameraConfig, DepthNoiseConfig
from warpswarm.sensor import DepthSensor
from warpswarm.world import SwarmWorld


def _pixels_showing_robot(distance: float, yaw: float, camera) -> int:
    world = SwarmWorld(None, robots_per_env=2, device="cpu", grid_spacing=2.0)
    lay = world.layout
    sensor = DepthSensor(world.model, lay.trunk_body, lay.robot_env, lay.robot_of_body, [None], camera=camera,
                         device="cpu", env_origin=lay.env_origin)

    def render(other_xy):
        world.reset_robots(np.array([0, 1]), xy=np.array([[0.0, 0.0], other_xy]), yaw=np.array([0.0, yaw]))
        newton.eval_fk(world.model, world.state.joint_q, world.state.joint_qd, world.state)
        sensor.rebuild_robot_bvh(world.state)
        return sensor.render(world.state).numpy()[0].copy()

    empty = render([50.0, 50.0])
    seen = render([distance, 0.0])
    return int((np.abs(seen - empty) > 0.05).sum())


@pytest.mark.parametrize("distance,yaw,minimum", [(1.7, 0.0, 5), (1.7, math.pi / 2, 5), (4.0, math.pi / 2, 1)])
def test_policy_camera_sees_a_robot_ahead(distance, yaw, minimum):
    camera = CameraConfig(supersample=POLICY_CAMERA.supersample, noise=DepthNoiseConfig(enabled=False))
    assert _pixels_showing_robot(distance, yaw, camera) >= minimum


def test_one_ray_per_pixel_can_miss_a_robot_straight_ahead():
    """Why the policy camera supersamples: at 16 x 12 rays a Go2 1.7 m ahead (rear view) falls between the rays."""
    camera = CameraConfig(supersample=1, noise=DepthNoiseConfig(enabled=False))
    assert _pixels_showing_robot(1.7, 0.0, camera) == 0
