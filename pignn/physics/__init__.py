"""Physics room: scenes, engines, conserved quantities. Imports nothing of torch_geometric or lightning."""
from .engines import ENGINES, simulate
from .scene import Scene, Trajectory, read_scenes, write_trajectories

__all__ = ["ENGINES", "Scene", "Trajectory", "read_scenes", "simulate", "write_trajectories"]
