"""
The simulated robot cell: a 4-joint arm on a walled table, in pymunk.

Plain Python (no rclpy). Two scenarios (paper Sec. 4.1, 4.2): object
arrangement and air hockey. The API (docs/DESIGN.md, "Cell API")::

    spec = scenario_spec('air_hockey')
    d = draw_distraction('air_hockey', stochasticity=0.5, seed=7, episode_id=123)
    ep = run_episode('air_hockey', controller, distraction=d, config=CellConfig())
    with Simulator('air_hockey') as sim:
        episodes = sim.evaluate(controllers, distractions)

Physics choices and units: docs/CELL.md.
"""

from raed_ros.cell.config import CellConfig, validate_config
from raed_ros.cell.distraction import Distraction, draw_distraction, validate_distraction
from raed_ros.cell.episode import Episode, GroundTruth, run_episode
from raed_ros.cell.scenarios import scenario_spec, ScenarioSpec, validate_controllers
from raed_ros.cell.simulator import Simulator

__all__ = ['CellConfig', 'Distraction', 'Episode', 'GroundTruth', 'ScenarioSpec', 'Simulator',
           'draw_distraction', 'run_episode', 'scenario_spec', 'validate_config',
           'validate_controllers', 'validate_distraction']
