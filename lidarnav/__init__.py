"""lidarnav: a navigation stack for wheeled mobile robots that see the world through LiDAR and a camera.

``import lidarnav`` registers the Gymnasium environments (ids ``lidarnav/...``) and selects numba's
``workqueue`` threading layer unless ``NUMBA_THREADING_LAYER`` is set (lidarnav/_threads.py).
"""

__version__ = "0.1.0"

from lidarnav._threads import choose_threading_layer as _choose_threading_layer  # noqa: E402

_choose_threading_layer()  # before any numba kernel runs: see lidarnav/_threads.py

from lidarnav.sim.envs import register_envs as _register_envs  # noqa: E402

_register_envs()
