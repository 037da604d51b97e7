"""Inverse kinematics of the KUKA, its joint limits and its RSI-like command interface."""

from facility.kuka_ik.ik import (
    KUKA_FLANGE_FRAME,
    KUKA_HOME_Q_RAD,
    KUKA_XML,
    IKSettings,
    IKStats,
    KukaCommandInterface,
    KukaIK,
    KukaKinematics,
)
from facility.kuka_ik.limits import KUKA_JOINT_NAMES, KUKA_SPEED_LIMITS_DEG_S, JointLimits

__all__ = [
    "KUKA_XML",
    "KUKA_FLANGE_FRAME",
    "KUKA_HOME_Q_RAD",
    "KUKA_JOINT_NAMES",
    "KUKA_SPEED_LIMITS_DEG_S",
    "JointLimits",
    "KukaKinematics",
    "IKSettings",
    "IKStats",
    "KukaIK",
    "KukaCommandInterface",
]
