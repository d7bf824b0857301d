"""lidarnav: a navigation stack for wheeled mobile robots that see the world through LiDAR and a camera."""

__version__ = "0.1.0"
