"""The state estimator between the sensors and the laws (issue 12, item 3): an error-state
EKF with a delayed horizon and an output predictor (ekf.py), configured by EstimatorConfig.

    Estimator(config).update(meas: Measurements) -> VehicleState | None
"""

from fcu.estimator.ekf import Estimator, EstimatorStatus
from fcu.estimator.ekf_config import EstimatorConfig, EstimatorConfigError

__all__ = ["Estimator", "EstimatorConfig", "EstimatorConfigError", "EstimatorStatus"]
