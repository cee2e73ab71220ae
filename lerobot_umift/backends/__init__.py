"""Robot backends: the one small interface that every arm backend implements.

The implementations live with what they wrap: MuJoCo in :mod:`lerobot_umift.sim.backend`, the UR5e +
WSG50 + CoinFT in :mod:`lerobot_umift.hardware.real_backend`, and the point-mass test plant in
:mod:`lerobot_umift.control.point_mass_backend`.
"""

from lerobot_umift.backends.interface import RobotBackend, RobotState, WrenchSamples

__all__ = ["RobotBackend", "RobotState", "WrenchSamples"]
