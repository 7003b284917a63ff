"""The simulated camera: a yaw and a gimbal pitch that turn towards their targets at rate
limits, so that pointing takes time as on a real vehicle (a Fotokite turns its whole body)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from hal.camera import PITCH_MAX_RAD, PITCH_MIN_RAD, CameraPose, wrap_rad

# a Fotokite Pro turns at about 90 deg/s; its gimbal pitches at about 60 deg/s
YAW_RATE_MAX_RAD_S = math.radians(90.0)
PITCH_RATE_MAX_RAD_S = math.radians(60.0)


@dataclass(slots=True)
class SimCamera:
    """Yaw and pitch state (rad) with their targets; either commanded as angles (``aim``) or
    as rates (``command_yaw_rate``, ``command_pitch_rate``: the ground station's form)."""

    yaw_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_target_rad: float | None = None
    pitch_target_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0  # a commanded rate, used while there is no yaw target
    pitch_rate_rad_s: float | None = None  # a commanded rate (None: the pitch target rules)
    yaw_rate_max_rad_s: float = YAW_RATE_MAX_RAD_S
    pitch_rate_max_rad_s: float = PITCH_RATE_MAX_RAD_S

    def aim(self, pose: CameraPose) -> None:
        self.yaw_target_rad = wrap_rad(pose.yaw_rad)
        self.pitch_target_rad = min(PITCH_MAX_RAD, max(PITCH_MIN_RAD, pose.pitch_rad))
        self.pitch_rate_rad_s = None

    def command_yaw_rate(self, rate_rad_s: float) -> None:
        self.yaw_target_rad = None
        m = self.yaw_rate_max_rad_s
        self.yaw_rate_rad_s = max(-m, min(m, rate_rad_s))

    def command_pitch_rate(self, rate_rad_s: float) -> None:
        m = self.pitch_rate_max_rad_s
        self.pitch_rate_rad_s = max(-m, min(m, rate_rad_s))

    def step(self, dt_s: float) -> None:
        if dt_s <= 0.0:
            return
        if self.yaw_target_rad is not None:
            err = wrap_rad(self.yaw_target_rad - self.yaw_rad)
            turn = max(-self.yaw_rate_max_rad_s * dt_s, min(self.yaw_rate_max_rad_s * dt_s, err))
        else:
            turn = self.yaw_rate_rad_s * dt_s
        self.yaw_rad = wrap_rad(self.yaw_rad + turn)
        if self.pitch_rate_rad_s is not None:
            pitch = self.pitch_rad + self.pitch_rate_rad_s * dt_s
        else:
            err = self.pitch_target_rad - self.pitch_rad
            lim = self.pitch_rate_max_rad_s * dt_s
            pitch = self.pitch_rad + max(-lim, min(lim, err))
        self.pitch_rad = min(PITCH_MAX_RAD, max(PITCH_MIN_RAD, pitch))  # the gimbal's stops

    @property
    def pose(self) -> CameraPose:
        return CameraPose(self.yaw_rad, self.pitch_rad)


__all__ = ["PITCH_RATE_MAX_RAD_S", "YAW_RATE_MAX_RAD_S", "SimCamera"]
