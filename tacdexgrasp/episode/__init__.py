"""One grasp episode on a rig: Algorithm 1 as a tick-driven stage machine (`Episode`).

- `runner.py` `Episode`: the rig, the method and the stage; `tick()` (observe, stage, guard,
  command, record), the stage actions (predict, grasp, transport) and the headless run with
  its parts for the bench's shared starts (`run_approach`, `run_grasp`, `finish`,
  `switch_method`);
- `stages.py` the stages, which operator action each allows (`LEGAL`), their time limits;
- `config.py` `EpisodeConfig` and its one builder from options (`episode_config`);
- `safety.py` the guards against faults: frozen pads, the command guard, solver failures,
  the set-down, rig faults (its module doc lists what the Episode does about each);
- `grasping.py` the prediction and grasping stages' actions (`predict`, `grasp`);
- `transport.py` the transport stage: its start, the lift's gate, the centre-of-mass probe
  and regrasps;
- `disturbances.py` mass, pours and pushes through the simulator's ground truth;
- `operator.py` the operator's actions and what the console reads of the rig.
"""

from tacdexgrasp.episode.config import EpisodeConfig, episode_config
from tacdexgrasp.episode.runner import Episode
from tacdexgrasp.episode.safety import Retrace
from tacdexgrasp.episode.stages import (
    ENGAGED,
    GRASP_STAGE_TIMEOUT,
    HOLDING,
    LEGAL,
    OPEN_WAIT,
    Stage,
    StageError,
)

__all__ = [
    "ENGAGED",
    "GRASP_STAGE_TIMEOUT",
    "HOLDING",
    "LEGAL",
    "OPEN_WAIT",
    "Episode",
    "EpisodeConfig",
    "Retrace",
    "Stage",
    "StageError",
    "episode_config",
]
