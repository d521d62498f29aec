"""
Representation learners: AE, RAED, RAED-KLPENALTY and RAED-LINPENALTY (issue 3).

The Models API of docs/DESIGN.md; architectures and open choices in docs/MODELS.md.
"""

from raed_ros.models.representation import make_representation, Representation
from raed_ros.models.training import TrainReport
from raed_ros.models.training_config import TrainingConfig

__all__ = ['make_representation', 'Representation', 'TrainingConfig', 'TrainReport']
