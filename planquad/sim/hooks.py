"""MuJoCo's process-global hooks, installed only around a run and always restored.

The control callback and the warning handler are global to the process
(docs/architecture.md, MuJoCo facts): a context manager installs each for the
duration of a block and puts the previous one back, also on exception.
"""

from __future__ import annotations

import contextlib

import mujoco


@contextlib.contextmanager
def control_callback(callback):
    """Install `callback` as mjcb_control for the duration of the block; restore the old one."""
    previous = mujoco.get_mjcb_control()
    mujoco.set_mjcb_control(callback)
    try:
        yield callback
    finally:
        mujoco.set_mjcb_control(previous)


@contextlib.contextmanager
def captured_warnings():
    """MuJoCo's warning texts, kept (in a list) instead of printed, for the block's duration."""
    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(lambda message: messages.append(message.strip()))
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)
