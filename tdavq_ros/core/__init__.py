"""The TD-AVQ learning core: plain numpy, no ROS, no simulator."""

from .checkpoint import CheckpointError, load, read_extra, save
from .config import CHOICES, FAITHFUL, LearnerConfig
from .grid import GridLearner
from .learner import TDLearner
from .merge import merge_candidates
from .quantizer import Codebook, UniformGrid
from .tdavq import TDAVQ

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
    "read_extra",
    "save",
]
