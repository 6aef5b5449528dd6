"""The shared ManiSkill environment behind the three stacking tasks.

Every task is the same world (a table, a robot, 3-10 catalogue objects, three
cameras) with a different goal template. Objects come from a fixed *pool* with one
actor per catalogue model, built once; each episode picks its objects from the pool
and parks the rest far out of view. This makes ``reset`` cheap (no reconfiguration)
while object identity, count and layout still change per episode, and ``reset(seed=s)``
gives the same state whatever ran before (see ``NeSyStackEnv._park_pool``).

Sensors are rendered only when asked: ``capture()`` renders chosen cameras on demand,
so skills can step the physics without paying for images (rendering dominates on CPU).
The scene and wrist cameras share one size (``camera_size``, 224 px) unless
``wrist_camera_size`` says otherwise, as ManiSkill's own tasks do: wrappers such as
ManiSkill's ``FlattenRGBDObservationWrapper`` stack every camera's image into one array.
Perception reads each view through its own intrinsics, so it is right at any size.

What the cameras deliver is the ``sensor`` model's (:mod:`nesy_maniskill.tasks.sensors`):
``capture()`` passes every view's colour and depth through it, with randomness drawn from
the episode seed and the number of views captured so far in the episode, so the same reset
seed and the same sequence of captures give the same images. ``domain_randomization``
varies the lights and the scene camera's pose per episode, from the same seed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import Any

import numpy as np
import sapien
import torch
from mani_skill.agents.registration import REGISTERED_AGENTS
from mani_skill.envs.sapien_env import BaseEnv
from mani_skill.sensors.camera import Camera, CameraConfig
from mani_skill.utils import sapien_utils
from mani_skill.utils.scene_builder.table import TableSceneBuilder
from mani_skill.utils.structs.pose import Pose
from mani_skill.utils.structs.types import SceneConfig, SimConfig
from transforms3d.euler import euler2quat

from nesy_maniskill.symbolic.atoms import GroundAtom, SymbolicState
from nesy_maniskill.symbolic.predicates import TOUCH_GAP, ground_truth_state, relation_matrices
from nesy_maniskill.tasks.assets import build_object, resolve_object_set
from nesy_maniskill.tasks.capture import (
    HUMAN_CAMERA,
    SCENE_CAMERA,
    WRIST_CAMERA,
    CameraCapture,
    RobotBody,
)
from nesy_maniskill.tasks.config import DEFAULT_CAMERA_SIZE, ROBOTS
from nesy_maniskill.tasks.objects import CATALOGUE, ObjectSpec
from nesy_maniskill.tasks.robots import OBSERVE_KEYFRAME
from nesy_maniskill.tasks.robots.body import RobotSurface
from nesy_maniskill.tasks.scenes import (
    MAX_OBJECTS,
    GoalTemplate,
    SceneLayout,
    check_num_objects,
    sample_scene,
)
from nesy_maniskill.tasks.sensors import DEFAULT_SENSOR, SensorModel, sensor_model
from nesy_maniskill.tasks.sensors.noisy import NoisySensorConfig
from nesy_maniskill.tasks.sensors.randomization import (
    DomainRandomizationConfig,
    SceneLights,
    jitter_pose,
    sample_lighting,
)
from nesy_maniskill.tasks.sensors.stereo import StereoConfig

FLOOR_Z = -0.9196429
_PARK_X = 4.0  # behind every camera
_PARK_Z = FLOOR_Z + 0.5  # in the air, touching nothing
_SCENE_CAMERA_POSE = sapien_utils.look_at(eye=[0.40, 0.0, 0.55], target=[-0.06, 0.0, 0.0]).sp
_CAPTURE_STREAM = 1
_RANDOMIZATION_STREAM = 2
"""Sub-streams of the episode seed (numpy ``SeedSequence`` entropy ``[seed, stream, ...]``),
so sensor noise and domain randomization never shift the layout's own draws."""


def _set_gravity(actor, on: bool) -> None:
    """Parked pool objects float without gravity; episode objects fall and rest as usual."""
    actor.disable_gravity = not on


def _panda_wrist_mount_pose() -> sapien.Pose:
    """Where panda_v3.urdf puts its RealSense, relative to ``panda_hand`` (for panda_v2)."""
    base = sapien.Pose(p=[0.035, 0, 0.036], q=euler2quat(0, -1.5707, 3.1415))
    return base * sapien.Pose(p=[0, 0.02, 0.0115])


def _render_backend() -> str:
    """The render device to ask ManiSkill for: its default (``gpu``) falls back to the CPU
    with a warning that "rendering might be disabled" wherever no CUDA device exists,
    although the CPU renders every camera fine; so ask for the CPU there."""
    return "gpu" if torch.cuda.is_available() else "cpu"


def _pixels(name: str, value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be a positive number of pixels, got {value!r}")
    return int(value)


class NeSyStackEnv(BaseEnv):
    """Base class; see the registered tasks in :mod:`nesy_maniskill.tasks.stacking`."""

    SUPPORTED_ROBOTS = list(ROBOTS)
    SUPPORTED_REWARD_MODES = ["none", "sparse"]
    TASK_NAME = "stack"
    DEFAULT_GOAL = "On(A,B)"
    DEFAULT_NUM_OBJECTS: tuple[int, int] = (3, 6)

    def __init__(
        self,
        *args: Any,
        robot_uids: str = "panda",
        num_objects: int | Sequence[int] | None = None,
        object_set: str = "auto",
        goal_template: str | None = None,
        prestack_prob: float = 0.5,
        camera_size: int = DEFAULT_CAMERA_SIZE,
        wrist_camera_size: int | None = None,
        robot_init_qpos_noise: float = 0.02,
        sensor: str = DEFAULT_SENSOR,
        domain_randomization: bool = False,
        **kwargs: Any,
    ) -> None:
        self.sensor: SensorModel = sensor_model(sensor)
        if not isinstance(domain_randomization, bool):
            raise ValueError(f"domain_randomization must be True or False, got {domain_randomization!r}")
        self.domain_randomization = domain_randomization
        self.randomization_config = DomainRandomizationConfig()
        self.noisy_config = NoisySensorConfig()
        self.stereo_config = StereoConfig()
        self._capture_count = 0
        if robot_uids not in self.SUPPORTED_ROBOTS:
            raise ValueError(f"unknown robot {robot_uids!r} for {type(self).__name__}; valid choices: {self.SUPPORTED_ROBOTS}")
        if kwargs.get("num_envs", 1) != 1:
            raise ValueError(
                "NeSy stacking tasks vary their objects per episode and run one scene per env "
                "(num_envs=1); run several with gymnasium's vector envs instead"
            )
        if not 0.0 <= prestack_prob <= 1.0:
            raise ValueError(f"prestack_prob must lie in [0, 1], got {prestack_prob}")
        self.num_objects_range = check_num_objects(
            self.DEFAULT_NUM_OBJECTS if num_objects is None else num_objects
        )
        self.object_set = resolve_object_set(object_set)
        self.goal_template = GoalTemplate.parse(goal_template or self.DEFAULT_GOAL)
        if len(self.goal_template.variables) > self.num_objects_range[1]:
            raise ValueError(
                f"goal {self.goal_template.text!r} needs {len(self.goal_template.variables)} objects, "
                f"num_objects allows at most {self.num_objects_range[1]}"
            )
        self.prestack_prob = prestack_prob
        self.camera_size = _pixels("camera_size", camera_size)
        self.wrist_camera_size = _pixels("wrist_camera_size", camera_size if wrist_camera_size is None else wrist_camera_size)
        kwargs["sensor_configs"] = self._sized_wrist(kwargs.get("sensor_configs"))
        self.robot_init_qpos_noise = robot_init_qpos_noise
        self.layout: SceneLayout | None = None
        kwargs.setdefault("render_backend", _render_backend())
        super().__init__(*args, robot_uids=robot_uids, **kwargs)

    # ------------------------------------------------------------------ physics
    @property
    def _default_sim_config(self):
        """ManiSkill's defaults with twice the solver iterations (30 position, 4 velocity).

        With the default 15 / 1, a tower of YCB convex decompositions (a can on a cube on a
        box) can keep rocking at centimetres per second for seconds after it is built, so
        the goal is true but never static; the skills benchmark lost 2-4 % of Simple and
        Deep Stack episodes that way, and none with these settings (PhysX's own advice:
        >= 20 position iterations where contacts must be stable).
        """
        return SimConfig(scene_config=SceneConfig(solver_position_iterations=30, solver_velocity_iterations=4))

    # ------------------------------------------------------------------ sensors
    def _sized_wrist(self, sensor_configs: dict | None) -> dict:
        """``sensor_configs`` with the wrist camera at ``wrist_camera_size``, unless the caller
        sized it (or every camera) there: the robots' own hand cameras (``panda_wristcam``,
        ``ur5``) are 128 px in their agent classes."""
        out = dict(sensor_configs or {})
        if "width" in out or "height" in out:
            return out
        wrist = dict(out.get(WRIST_CAMERA) or {})
        wrist.setdefault("width", self.wrist_camera_size)
        wrist.setdefault("height", self.wrist_camera_size)
        out[WRIST_CAMERA] = wrist
        return out

    @property
    def _default_sensor_configs(self):
        if self.domain_randomization:  # on its mount, posed per episode
            pose, mount = sapien.Pose(), self._camera_mount
        else:
            pose, mount = _SCENE_CAMERA_POSE, None
        cams = [
            CameraConfig(
                SCENE_CAMERA, pose, self.camera_size, self.camera_size, np.deg2rad(62), 0.01, 10, mount=mount
            )
        ]
        if self.robot_uids == "panda":  # panda_v2 has no camera of its own
            cams.append(
                CameraConfig(
                    WRIST_CAMERA, _panda_wrist_mount_pose(), self.wrist_camera_size, self.wrist_camera_size,
                    np.pi / 2, 0.01, 10,
                    mount=self.agent.robot.links_map["panda_hand"],
                )
            )
        return cams

    @property
    def _default_human_render_camera_configs(self):
        pose = sapien_utils.look_at([0.55, 0.65, 0.55], [-0.05, 0.0, 0.05])
        return CameraConfig(HUMAN_CAMERA, pose, 512, 512, 1.0, 0.01, 100)

    def capture(self, cameras: Sequence[str] = (SCENE_CAMERA,)) -> dict[str, CameraCapture]:
        """Render the named cameras now, one :class:`CameraCapture` per camera uid.

        Works in every obs mode: the sensors are rendered here, from ManiSkill's own
        ``get_obs`` and ``get_params`` of each camera (segmentation: per-scene ids).
        """
        unknown = [c for c in cameras if c not in self.scene.sensors]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; valid choices: {list(self.scene.sensors)}")
        self.scene.update_render(update_sensors=True, update_human_render_cameras=False)
        robot = self.robot_body()
        out: dict[str, CameraCapture] = {}
        for uid in cameras:
            sensor = self.scene.sensors[uid]
            assert isinstance(sensor, Camera)
            sensor.capture()
            data = sensor.get_obs(rgb=True, depth=True, position=False, segmentation=True)
            data.update(sensor.get_params())
            out[uid] = self._sense(CameraCapture.from_sensor_data(uid, data, robot, sensor=self.sensor))
        return out

    def _sense(self, capture: CameraCapture) -> CameraCapture:
        """``capture`` as the ``sensor`` model delivers it (``ideal``: as rendered)."""
        rng = np.random.default_rng([int(self._episode_seed[0]), _CAPTURE_STREAM, self._capture_count])
        self._capture_count += 1
        return self.sensor.sense(self, capture, rng)

    def _setup_sensors(self, options: dict):
        """ManiSkill's sensors, then what the sensor model builds on them (``stereo``: an IR
        pair on the scene and wrist cameras' own entities plus the projector, see :mod:`.sensors.stereo`)."""
        super()._setup_sensors(options)
        self.sensor.setup(self)

    def _load_lighting(self, options: dict):
        """ManiSkill's default lights, built so that each episode can vary them under
        ``domain_randomization`` (otherwise exactly ManiSkill's own)."""
        if not self.domain_randomization:
            return super()._load_lighting(options)
        self._lights = SceneLights(self.scene.sub_scenes[0], shadow=self.enable_shadow)

    # ------------------------------------------------------------------ loading
    def _load_agent(self, options: dict):
        """The robot where its ``observe`` keyframe stands it (the agent class says where)."""
        observe = REGISTERED_AGENTS[self.robot_uids].agent_cls.keyframes[OBSERVE_KEYFRAME]
        super()._load_agent(options, observe.pose)
        self._robot_surface: RobotSurface | None = None

    def _load_scene(self, options: dict):
        self.table_scene = TableSceneBuilder(env=self, robot_init_qpos_noise=self.robot_init_qpos_noise)
        self.table_scene.build()
        self.pool = {
            spec.model_id: build_object(self.scene, spec, self.object_set, spec.model_id, self._park_pose(i))
            for i, spec in enumerate(CATALOGUE)
        }
        if self.domain_randomization:
            builder = self.scene.create_actor_builder()
            builder.initial_pose = _SCENE_CAMERA_POSE
            self._camera_mount = builder.build_kinematic(name="scene_camera_mount")

    @staticmethod
    def _park_pose(i: int) -> sapien.Pose:
        """Pool slot ``i``: 0.4 m apart (wider than any object plus contact offsets), in the air."""
        return sapien.Pose(p=[_PARK_X, 0.4 * i - 2.0, _PARK_Z])

    # ------------------------------------------------------------------ episodes
    def _initialize_episode(self, env_idx: torch.Tensor, options: dict):
        rng = np.random.default_rng(int(self._episode_seed[0]))
        self.layout = sample_scene(rng, self._episode_num_objects(options), self.goal_template, self.prestack_prob)
        self.objects = {o.name: self.pool[o.spec.model_id] for o in self.layout.objects}
        self.object_specs = {o.name: o.spec for o in self.layout.objects}
        self._park_pool()
        for o in self.layout.objects:
            q = euler2quat(0, 0, o.yaw)
            pose = Pose.create_from_pq(p=torch.tensor([o.position]), q=torch.tensor(np.asarray([q])))
            self.objects[o.name].set_pose(pose)
            _set_gravity(self.objects[o.name], True)
        self._reset_robot(rng)
        self._settle()
        self._capture_count = 0
        if self.domain_randomization:
            self._randomize(np.random.default_rng([int(self._episode_seed[0]), _RANDOMIZATION_STREAM]))

    def _randomize(self, rng: np.random.Generator) -> None:
        """This episode's lights and scene-camera pose (see :mod:`.sensors.randomization`)."""
        self._lights.apply(sample_lighting(rng, self.randomization_config))
        self._camera_mount.set_pose(Pose.create(jitter_pose(_SCENE_CAMERA_POSE, rng, self.randomization_config)))

    def _park_pool(self) -> None:
        """Park every pool object at rest in its own slot, gravity off, and step PhysX once.

        Poses and velocities are not all of PhysX's state: contact pairs, their cached
        manifolds and friction anchors, and the order in which pairs were made persist
        across ``set_pose``. Objects re-posed straight from the last episode therefore
        settled differently (DeepStack seed 2000 by up to 4e-3 in its observation after
        another episode), and objects parked on the floor kept rocking chaotically, which
        changed the solver's constraint order for the table too. Parked apart in the air,
        nothing touches, so one step drops every pair of every pool object and leaves them
        exactly where they are; the layout's pairs are then made afresh. Primitive scenes
        now repeat to float precision; YCB meshes that are still bouncing at t = 0 can keep
        a sub-millimetre residual (PhysX's internal pair order), where reconfiguring each
        reset (seconds) would be the only cure.
        """
        for i, spec in enumerate(CATALOGUE):
            actor = self.pool[spec.model_id]
            _set_gravity(actor, False)
            actor.set_pose(self._park_pose(i))
            actor.set_linear_velocity(torch.zeros(1, 3))
            actor.set_angular_velocity(torch.zeros(1, 3))
        self.scene.step()

    def _episode_num_objects(self, options: dict) -> tuple[int, int]:
        """The object-count range of this episode: ``reset(options={"num_objects": n})``
        (an int or a (low, high) range) overrides the constructor's for one episode, so a
        benchmark can fill object-count bands without building one env per band."""
        if "num_objects" not in options:
            return self.num_objects_range
        lo, hi = check_num_objects(options["num_objects"])
        need = len(self.goal_template.variables)
        if hi < need:
            raise ValueError(
                f"reset option num_objects={options['num_objects']!r}: goal {self.goal_template.text!r} "
                f"needs at least {need} objects"
            )
        return max(lo, need), hi

    def _reset_robot(self, rng: np.random.Generator) -> None:
        """To the agent's ``observe`` keyframe, the arm joints jittered by ``robot_init_qpos_noise``."""
        observe = self.agent.keyframes[OBSERVE_KEYFRAME]
        qpos = np.asarray(observe.qpos, dtype=np.float64)
        noise = rng.normal(0.0, self.robot_init_qpos_noise, size=len(qpos))
        noise[-self._num_gripper_joints():] = 0.0
        self.agent.reset(torch.tensor(qpos + noise, dtype=torch.float32)[None])
        self.agent.robot.set_pose(observe.pose)
        self._rest_qpos = self.agent.robot.get_qpos().clone()
        # Hold the arm where it is while the objects settle, whatever the last episode commanded.
        self.agent.robot.set_joint_drive_targets(self._rest_qpos, joints=self.agent.robot.get_active_joints())

    def _num_gripper_joints(self) -> int:
        return 2  # both robots carry a two-finger parallel gripper

    def _settle(self, steps: int = 25) -> None:
        """Let stacks come to rest so contacts (Touching, On) are real at t = 0."""
        for _ in range(steps):
            self.scene.step()
        self.agent.robot.set_qpos(self._rest_qpos)
        self.agent.robot.set_qvel(torch.zeros_like(self._rest_qpos))

    # ------------------------------------------------------------------ symbols
    @property
    def object_names(self) -> tuple[str, ...]:
        return self.layout.names if self.layout else ()

    @property
    def goal(self) -> tuple[GroundAtom, ...]:
        """This episode's goal: a conjunction of On / Clear atoms over ``object_names``."""
        return self.layout.goal if self.layout else ()

    def catalogue(self) -> tuple[ObjectSpec, ...]:
        """The catalogue entries of this episode's objects, in name order: what a robot is
        told about the objects it may meet (names, shapes, sizes, looks), not where they are.
        The looks are those of the objects this env built (``object_set``)."""
        return tuple(replace(self.object_specs[n], looks=self.object_set) for n in self.object_names)

    def robot_body(self) -> RobotBody:
        """The robot's joint positions and its collision surface posed by its own forward
        kinematics (see :mod:`nesy_maniskill.tasks.robots.body`): proprioception, no scene state."""
        if self._robot_surface is None:
            self._robot_surface = RobotSurface(self.agent.robot)
        return self._robot_surface.body()

    def object_segmentation_ids(self) -> dict[str, int]:
        """Per-scene segmentation id of each episode object (what the segmentation image holds)."""
        return {n: int(a.per_scene_id[0]) for n, a in self.objects.items()}

    def object_poses(self) -> dict[str, np.ndarray]:
        """The simulator's true pose of each episode object, in name order: a (4, 4) world
        transform (float32, as PhysX holds it). The one reader of the true poses: scoring,
        labels, the oracle's estimates and the privileged translators all start here."""
        return {n: self.objects[n].pose.to_transformation_matrix()[0].cpu().numpy() for n in self.object_names}

    def object_boxes(self) -> tuple[np.ndarray, np.ndarray]:
        """True world AABBs (lo, hi), each (N, 3), of the episode's objects in name order."""
        lo, hi = [], []
        for name, pose in self.object_poses().items():
            half = np.abs(pose[:3, :3]) @ self.object_specs[name].half_size
            lo.append(pose[:3, 3] - half)
            hi.append(pose[:3, 3] + half)
        return np.asarray(lo), np.asarray(hi)

    def object_contacts(self) -> np.ndarray:
        """(N, N) bool: PhysX's narrow phase has a contact point between the two objects
        closer than ``TOUCH_GAP`` (pressing contacts and near-touching sides alike)."""
        names = self.object_names
        # an entity's per-scene id (its segmentation id) names it publicly in a single-scene env
        index = {int(self.objects[n].per_scene_id[0]): i for i, n in enumerate(names)}
        contacts = np.zeros((len(names), len(names)), dtype=bool)
        for c in self.scene.get_contacts():
            a = index.get(c.bodies[0].entity.per_scene_id)
            b = index.get(c.bodies[1].entity.per_scene_id)
            if a is None or b is None or a == b:
                continue
            if any(p.separation < TOUCH_GAP for p in c.points):
                contacts[a, b] = contacts[b, a] = True
        return contacts

    def symbolic_state(self) -> SymbolicState:
        """Every true atom of the current scene (the simulator's ground truth, for labels and scoring)."""
        lo, hi = self.object_boxes()
        return ground_truth_state(self.object_names, lo, hi, self.object_contacts())

    def holding(self) -> str | None:
        """The object the gripper holds, if any."""
        for name, actor in self.objects.items():
            if bool(self.agent.is_grasping(actor)[0]):
                return name
        return None

    # ------------------------------------------------------------------ scoring
    def evaluate(self):
        lo, hi = self.object_boxes()
        truth = relation_matrices(lo, hi, self.object_contacts())
        idx = {n: i for i, n in enumerate(self.object_names)}
        holds = [bool(truth[a.relation][tuple(idx[x] for x in a.args)]) for a in self.goal]
        involved = {x for a in self.goal for x in a.args}
        static = all(bool(self.objects[n].is_static(lin_thresh=1e-2, ang_thresh=0.5)[0]) for n in involved)
        grasping = self.holding() is not None
        success = all(holds) and static and not grasping
        return {
            "success": torch.tensor([success]),
            "goal_atoms_satisfied": torch.tensor([sum(holds)]),
            "objects_static": torch.tensor([static]),
            "is_grasping": torch.tensor([grasping]),
        }

    def compute_sparse_reward(self, obs: Any, action: torch.Tensor, info: dict):
        return info["success"].float()

    # ------------------------------------------------------------------ observations
    def _get_obs_extra(self, info: dict):
        obs = dict(tcp_pose=self.agent.tcp.pose.raw_pose)
        if "state" in self.obs_mode:
            # Padded to MAX_OBJECTS and flattened, so the state space is fixed across episodes.
            poses = torch.zeros(1, MAX_OBJECTS, 7)
            sizes = torch.zeros(1, MAX_OBJECTS, 3)
            mask = torch.zeros(1, MAX_OBJECTS)
            for i, name in enumerate(self.object_names):
                poses[0, i] = self.objects[name].pose.raw_pose[0]
                sizes[0, i] = torch.tensor(self.object_specs[name].size)
                mask[0, i] = 1.0
            obs.update(object_pose=poses.flatten(1), object_size=sizes.flatten(1), object_mask=mask)
        return obs
