"""spd_vr: simulation teleoperation in a Quest 3 headset: sim server, WebXR client, pedal, recording.

    collection = Collection(CollectionConfig(scene="jenga", operator="ana"))
    server = SimServer(SimLoop(collection), ServerConfig(port=8765))
    server.start(); print(server.url)     # open it in the headset (see README.md)

The package API is what this module re-exports; `spd collect` runs `collect_command(argv)`. Besides the
headset: scored, recorded trials in sim (`TrialResult`) by the scripted operator (`run_scripted_episode`) or by a
policy in spd-sim's `ClosedLoop` (`rollout`, `evaluate_policies`), and the episode debugger (`serve_episode`).
"""

__version__ = "0.1.0"

from spd_vr._collect_command import main as collect_command
from spd_vr._collection_session import ActionOutcome as ActionOutcome
from spd_vr._collection_session import Collection as Collection
from spd_vr._collection_session import CollectionConfig as CollectionConfig
from spd_vr._episode_view import serve_episode as serve_episode
from spd_vr._errors import InvalidConfigError as InvalidConfigError
from spd_vr._errors import MessageRejected as MessageRejected
from spd_vr._errors import SpdVrError as SpdVrError
from spd_vr._errors import UnknownScriptedTask as UnknownScriptedTask
from spd_vr._evaluation import EVAL_SEED_BASE as EVAL_SEED_BASE
from spd_vr._evaluation import EvalConfig as EvalConfig
from spd_vr._evaluation import EvalReport as EvalReport
from spd_vr._evaluation import EvalRow as EvalRow
from spd_vr._evaluation import evaluate_policies as evaluate_policies
from spd_vr._frames import WorldPlacement as WorldPlacement
from spd_vr._messages import HandsMessage as HandsMessage
from spd_vr._messages import MeshMessage as MeshMessage
from spd_vr._messages import PosesMessage as PosesMessage
from spd_vr._pedal import PedalKeys as PedalKeys
from spd_vr._policy_rollout import rollout as rollout
from spd_vr._scripted import run_scripted_episode as run_scripted_episode
from spd_vr._scripted import scripted_tasks as scripted_tasks
from spd_vr._server import ServerConfig as ServerConfig
from spd_vr._server import SimServer as SimServer
from spd_vr._sim_loop import SimLoop as SimLoop
from spd_vr._sim_loop import SimLoopConfig as SimLoopConfig
from spd_vr._trial import TrialResult as TrialResult
from spd_vr._trial import summarize_trials as summarize_trials
from spd_vr._vr_calibration import CalibrationTimeout as CalibrationTimeout
from spd_vr._vr_calibration import calibrate_in_vr as calibrate_in_vr


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench vr`: the collection server's tick per scene; argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_vr._bench import run

    return run(list(argv or []))


__all__ = [
    "EVAL_SEED_BASE",
    "ActionOutcome",
    "CalibrationTimeout",
    "Collection",
    "CollectionConfig",
    "EvalConfig",
    "EvalReport",
    "EvalRow",
    "HandsMessage",
    "InvalidConfigError",
    "MeshMessage",
    "MessageRejected",
    "PedalKeys",
    "PosesMessage",
    "ServerConfig",
    "SimLoop",
    "SimLoopConfig",
    "SimServer",
    "SpdVrError",
    "TrialResult",
    "UnknownScriptedTask",
    "WorldPlacement",
    "__version__",
    "calibrate_in_vr",
    "collect_command",
    "evaluate_policies",
    "rollout",
    "run_bench",
    "run_scripted_episode",
    "scripted_tasks",
    "serve_episode",
    "summarize_trials",
]
