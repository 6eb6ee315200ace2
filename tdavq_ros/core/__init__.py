"""The TD-AVQ learning core: plain numpy, no ROS, no simulator."""

from .checkpoint import CheckpointError, load, save
from .config import CHOICES, FAITHFUL, LearnerConfig
from .learner import TDAVQ, GridLearner, TDLearner, merge_candidates
from .quantizer import Codebook, UniformGrid

__all__ = [
    "CHOICES",
    "FAITHFUL",
    "TDAVQ",
    "CheckpointError",
    "Codebook",
    "GridLearner",
    "LearnerConfig",
    "TDLearner",
    "UniformGrid",
    "load",
    "merge_candidates",
    "save",
]
