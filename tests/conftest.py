"""Shared fixtures: the shipped platforms, a smooth analytic test trajectory, an instantiated FMU."""

from __future__ import annotations

import numpy as np
import pytest

import stewart_core as sc


@pytest.fixture(params=sc.BUILTIN_PLATFORMS)
def platform(request) -> sc.PlatformParams:
    return sc.builtin_params(request.param)


class SineMotion:
    """pose(t) = home + A sin(w t + phi) per axis, with exact first and second derivatives."""

    def __init__(self, home, amplitude, omega_rad_s, phase_rad):
        self.home = np.asarray(home, float)
        self.a = np.asarray(amplitude, float)
        self.w = np.asarray(omega_rad_s, float)
        self.phi = np.asarray(phase_rad, float)

    def pose(self, t):
        return self.home + self.a * np.sin(self.w * t + self.phi)

    def pose_dot(self, t):
        return self.a * self.w * np.cos(self.w * t + self.phi)

    def pose_ddot(self, t):
        return -self.a * self.w**2 * np.sin(self.w * t + self.phi)


@pytest.fixture
def sine_motion(platform) -> SineMotion:
    return SineMotion(platform.home_pose, [0.03, -0.02, 0.04, 0.08, -0.06, 0.25],
                      [2.1, 1.7, 3.3, 2.9, 1.3, 4.1], [0.3, 1.1, -0.4, 0.8, 2.0, -1.2])


@pytest.fixture
def slave(kind):
    """An instantiated FMU of build ``kind`` (the test module parametrizes ``kind``), freed afterwards."""
    from test_fmu_support import Slave

    s = Slave(kind=kind)
    yield s
    s.free()
