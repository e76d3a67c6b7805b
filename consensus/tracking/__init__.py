"""Tracking a moving target (Algorithm 1): the filters, the motion and the fused estimate.

The central EKF (``ekf``) and its runner with the movers of the sensors (``central``), the
information filter (``infofilter``), the consensus fusion with no central filter
(``fusion``, its rounds ``info_rounds`` and its figures ``metrics``), the target's motion
(``motion``) and the range measurements (``ranging``).
"""
