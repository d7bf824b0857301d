"""World model: the 2.5D Scene, occupancy grids, generators and importers."""

from lidarnav.world.grid import OccupancyGrid, grid_to_rectangles, rasterize
from lidarnav.world.io import load_scene, save_scene, scene_from_dict, scene_to_text
from lidarnav.world.scene import DEFAULT_MATERIALS, Material, Region, Scene, Solid

__all__ = [
    "DEFAULT_MATERIALS",
    "Material",
    "OccupancyGrid",
    "Region",
    "Scene",
    "Solid",
    "grid_to_rectangles",
    "load_scene",
    "rasterize",
    "save_scene",
    "scene_from_dict",
    "scene_to_text",
]
