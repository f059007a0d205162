"""vbpsmc-gym: PID, PSMC and VB-PSMC position servos as a safety shield for RL on MuJoCo.

``import vbpsmc_gym`` registers ``VBPSMCArm-v0``; ``gym.make("vbpsmc_gym:VBPSMCArm-v0")``
works without the import.
"""

from __future__ import annotations

import os
import sys
import warnings

from gymnasium.envs.registration import register, registry


def has_display() -> bool:
    """Whether a window can open here: on macOS and Windows always, elsewhere with X11 or Wayland.

    ``render_mode="human"`` needs one (MuJoCo's viewer ends the process when it finds none);
    without one the package renders through EGL.
    """
    if sys.platform in ("darwin", "win32"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


# Headless rendering by default; MuJoCo reads MUJOCO_GL when it is first imported (gymnasium's
# registration does not import it).
if "MUJOCO_GL" not in os.environ and not has_display():
    if "mujoco" in sys.modules:  # too late: MuJoCo has chosen GLFW, which needs a display
        warnings.warn(
            "mujoco was imported before vbpsmc_gym, with MUJOCO_GL unset and no display: "
            'MuJoCo has chosen GLFW, so render_mode="rgb_array" will fail in this process. '
            "Set MUJOCO_GL=egl in the environment before importing mujoco (or import "
            "vbpsmc_gym first).",
            RuntimeWarning,
            stacklevel=2,
        )
    os.environ["MUJOCO_GL"] = "egl"  # still: a spawned process imports mujoco afresh

__version__ = "0.1.0"

ENV_ID = "VBPSMCArm-v0"
MAX_EPISODE_STEPS = 200  # 4 s at the default control_dt = 0.02 s

if ENV_ID not in registry:
    register(
        id=ENV_ID,
        entry_point="vbpsmc_gym.envs.arm:VBPSMCArmEnv",
        vector_entry_point="vbpsmc_gym.envs.vector:VBPSMCArmVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
# Gymnasium's MuJoCo envs behind the servo (vbpsmc_gym.servo_shield.ServoShield), with their
# own time limits (Reacher-v5: 50 steps, Pusher-v5: 100).
for _id, _peer, _steps in (("VBPSMCReacher-v0", "Reacher", 50), ("VBPSMCPusher-v0", "Pusher", 100)):
    if _id not in registry:
        register(
            id=_id,
            entry_point=f"vbpsmc_gym.servo_shield:shielded_{_peer.lower()}",
            max_episode_steps=_steps,
        )


def set_mujoco_timers(enabled: bool) -> bool:
    """Switch MuJoCo's profiling timers (``mjData.timer``) on or off, process-wide.

    Off makes this arm's physics about 1.5x faster, bit-identically; see
    :func:`vbpsmc_gym.envs._mjcall.set_mujoco_timers`. Returns whether they were on.
    """
    from vbpsmc_gym.envs._mjcall import set_mujoco_timers as switch

    return switch(enabled)


__all__ = ["ENV_ID", "MAX_EPISODE_STEPS", "__version__", "has_display", "set_mujoco_timers"]
