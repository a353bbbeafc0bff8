"""The default sensing range: how far from the robot a pair is measured closely.

One number, written once: the thesis's influence distance rho0 = 0.3 m of the distance field
(5.1), which is also the default sensing range (``[avoidance] sensing_range``), the
estimator's and the exact backend's range, and the distance scale the report draws when a
run does not say.
"""

from __future__ import annotations

__all__ = ["DEFAULT_RANGE"]

#: Default influence distance rho0 and sensing range [m].
DEFAULT_RANGE = 0.3
