"""lidarnav: a navigation stack for wheeled mobile robots that see the world through LiDAR and a camera.

``import lidarnav`` registers the Gymnasium environments (ids ``lidarnav/...``).
"""

__version__ = "0.1.0"

from lidarnav.sim.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
