"""State estimation from proprioceptive sensors (IMU and joint encoders)."""

from pronghorn.estimation.ekf import EkfParams, LeggedEkf

__all__ = ["EkfParams", "LeggedEkf"]
