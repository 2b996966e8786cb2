"""Gymnasium environments of nms_gym (registered by ``import nms_gym``)."""

from .hip_swing import HipSwingEnv, HipSwingVectorEnv

__all__ = ["HipSwingEnv", "HipSwingVectorEnv"]
