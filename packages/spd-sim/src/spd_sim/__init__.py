"""spd_sim: the 56-DoF bimanual robot, scenes, task registry, rubrics and contact queries.

The package API is what this module re-exports; submodules starting with `_` are internal.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from spd_sim import _tasks as tasks
from spd_sim import assets as assets
from spd_sim import joints as joints
from spd_sim import rates as rates
from spd_sim._actuation import SERVO_ACTUATION as SERVO_ACTUATION
from spd_sim._actuation import Actuation as Actuation
from spd_sim._actuation import actuation_name as actuation_name
from spd_sim._body_meshes import body_meshes as body_meshes
from spd_sim._body_meshes import mesh_textures as mesh_textures
from spd_sim._body_meshes import render_geom_groups as render_geom_groups
from spd_sim._closed_loop import ClosedLoop as ClosedLoop
from spd_sim._closed_loop import ClosedLoopPolicy as ClosedLoopPolicy
from spd_sim._closed_loop import CommandFilter as CommandFilter
from spd_sim._closed_loop import HoldPolicy as HoldPolicy
from spd_sim._contacts import ContactIndex as ContactIndex
from spd_sim._contacts import contact_index as contact_index
from spd_sim._contacts import hand_object_contacts as hand_object_contacts
from spd_sim._contacts import hands_touching as hands_touching
from spd_sim._contacts import touching_bodies as touching_bodies
from spd_sim._contacts import touching_geoms as touching_geoms
from spd_sim._errors import InvalidInputError as InvalidInputError
from spd_sim._errors import InvalidTaskSample as InvalidTaskSample
from spd_sim._errors import MenagerieModelError as MenagerieModelError
from spd_sim._errors import MissingDependencyError as MissingDependencyError
from spd_sim._errors import SpdSimError as SpdSimError
from spd_sim._errors import UnknownNameError as UnknownNameError
from spd_sim._physics import DEFAULT_PHYSICS as DEFAULT_PHYSICS
from spd_sim._physics import PhysicsOptions as PhysicsOptions
from spd_sim._physics import apply_physics_options as apply_physics_options
from spd_sim._progress_rubrics import RUBRICS as RUBRICS
from spd_sim._progress_rubrics import Rubric as Rubric
from spd_sim._progress_rubrics import SpellingFirstLetter as SpellingFirstLetter
from spd_sim._progress_rubrics import SpellingWord as SpellingWord
from spd_sim._progress_rubrics import make_rubric as make_rubric
from spd_sim._robot import CAMERA_NAMES as CAMERA_NAMES
from spd_sim._robot import D405 as D405
from spd_sim._robot import D405_COLOR as D405_COLOR
from spd_sim._robot import FINGERTIP_SITES as FINGERTIP_SITES
from spd_sim._robot import HOME_ARM_Q_RAD as HOME_ARM_Q_RAD
from spd_sim._robot import PALM_BODIES as PALM_BODIES
from spd_sim._robot import WRIST_SITES as WRIST_SITES
from spd_sim._robot import CameraIntrinsics as CameraIntrinsics
from spd_sim._robot import PinholeIntrinsics as PinholeIntrinsics
from spd_sim._robot import RobotConfig as RobotConfig
from spd_sim._robot import SensorCrop as SensorCrop
from spd_sim._robot import actuator_ids as actuator_ids
from spd_sim._robot import add_robot as add_robot
from spd_sim._robot import home_qpos as home_qpos
from spd_sim._robot import joint_dof_adr as joint_dof_adr
from spd_sim._robot import joint_qpos_adr as joint_qpos_adr
from spd_sim._robot import robot_geom_filter as robot_geom_filter
from spd_sim._robot import robot_model as robot_model
from spd_sim._robot import robot_spec as robot_spec
from spd_sim._sampling import Sampler as Sampler
from spd_sim._sampling import TaskSample as TaskSample
from spd_sim._scene import Scene as Scene
from spd_sim._scene import SceneConfig as SceneConfig
from spd_sim._scene import SceneObject as SceneObject
from spd_sim._scenes.registry import SCENES as SCENES
from spd_sim._scenes.registry import scene_names as scene_names
from spd_sim._target_domain import TargetDomain as TargetDomain
from spd_sim._task_scorer import TaskScorer as TaskScorer
from spd_sim._task_scorer import scorable_tasks as scorable_tasks
from spd_sim._task_scorer import task_scorer as task_scorer
from spd_sim._tasks import Task as Task
from spd_sim._tasks import build_scene as build_scene
from spd_sim._tasks import list_tasks as list_tasks
from spd_sim._tasks import reconstruct as reconstruct
from spd_sim._tasks import register as register
from spd_sim._tasks import reset_task as reset_task
from spd_sim._viser_view import SceneView as SceneView
from spd_sim._viser_view import serve_scene as serve_scene
from spd_sim._viser_view import served_url as served_url
from spd_sim._viser_view import viser_url as viser_url

if TYPE_CHECKING:
    import numpy as np

__version__ = "0.1.0"


def run_bench(argv: list[str] | None = None) -> dict:
    """`spd bench sim`: physics speed per scene (steps/s, contacts, real-time factor); argv as the command's options, returns one JSON-able dict (keys name figure and unit)."""
    from spd_sim._bench import run

    return run(list(argv or []))


def push_target(scene: Scene) -> tuple[str, np.ndarray, float]:
    """(body, unit push direction in the world xy plane, half extent along it [m]) of the object the benches'
    pushing hand pushes: the Jenga tower's layer-8 middle brick along its length, else the free object nearest
    the objects' centroid; always away from the robot (`spd bench sim` and spd-vr's bench share it)."""
    from spd_sim._bench import push_target as target

    return target(scene)


__all__ = [
    "CAMERA_NAMES",
    "D405",
    "D405_COLOR",
    "DEFAULT_PHYSICS",
    "FINGERTIP_SITES",
    "HOME_ARM_Q_RAD",
    "PALM_BODIES",
    "RUBRICS",
    "SCENES",
    "SERVO_ACTUATION",
    "WRIST_SITES",
    "Actuation",
    "CameraIntrinsics",
    "ClosedLoop",
    "ClosedLoopPolicy",
    "CommandFilter",
    "ContactIndex",
    "HoldPolicy",
    "InvalidInputError",
    "InvalidTaskSample",
    "MenagerieModelError",
    "MissingDependencyError",
    "PhysicsOptions",
    "PinholeIntrinsics",
    "RobotConfig",
    "Rubric",
    "Sampler",
    "Scene",
    "SceneConfig",
    "SceneObject",
    "SceneView",
    "SensorCrop",
    "SpdSimError",
    "SpellingFirstLetter",
    "SpellingWord",
    "TargetDomain",
    "Task",
    "TaskSample",
    "TaskScorer",
    "UnknownNameError",
    "actuation_name",
    "actuator_ids",
    "add_robot",
    "apply_physics_options",
    "assets",
    "body_meshes",
    "build_scene",
    "contact_index",
    "hand_object_contacts",
    "hands_touching",
    "home_qpos",
    "joint_dof_adr",
    "joint_qpos_adr",
    "joints",
    "list_tasks",
    "make_rubric",
    "mesh_textures",
    "push_target",
    "rates",
    "reconstruct",
    "register",
    "render_geom_groups",
    "reset_task",
    "robot_geom_filter",
    "robot_model",
    "robot_spec",
    "run_bench",
    "scene_names",
    "scorable_tasks",
    "serve_scene",
    "served_url",
    "task_scorer",
    "tasks",
    "touching_bodies",
    "touching_geoms",
    "viser_url",
]
