"""The ``rgbd`` translator: relation beliefs from the sensors alone.

Segments come from :mod:`.segments`, their identities from :mod:`.identity`.

**Model fit (``fit=True``, the default).** Each identified segment (an object of its
identity distribution carries at least ``fit_min_weight``) is fitted with the catalogue
model of every object its distribution names that strongly (:mod:`.pose_fit`: the YCB
mesh or its primitive, upright on the measured support, point-to-plane ICP), and the
best-scoring fit stands: its position and yaw, and the catalogue size blended with the
measured one by the identity's weight on that model (``c catalogue + (1 - c) measured``;
the hidden lower parts come from the model, not from the visible outline). The
estimate's covariance is the fit's; the relations' stds come from it (``sigma_xy`` the
rms of the x and y stds, ``sigma_top`` / ``sigma_bottom`` the height's std), widened by
what the size blend leaves open (half of ``(1 - c)`` times the measured-vs-catalogue
difference, and half the spread of the heights under the identity distribution).

Segments are fitted bottom-up: one standing on another rests on the lower one's *fitted*
top (with its std), not on the lower segment's outline. In a tower the segments bleed
into each other at the seams (the smoke protocol's Simple Stack, seed 1: a soup can on a
Rubik's cube on a sugar box, the cube's segment reaching 4 cm up the can), so the measured
tops are where the seams are and the models are where the objects are
(``tests/perception/test_rgbd_fit.py``).

**Measured box (unidentified segments, a failed fit, or ``fit=False``).** The
segment gets an upright box with stds as the ``geometric`` translator builds them
(top from its top face, footprint from the oriented rectangle, bottom snapped to its
support when close or when its lower outline is hidden; the stds from the one model
both share, :mod:`~nesy_maniskill.perception.box_uncertainty`), with the catalogue filling
in what the view misses: the footprint is at least the identified object's
(``max(measured, c * catalogue)``, ``c`` the identity's confidence), and a bottom not
snapped is pulled towards ``top - catalogue height`` with weight ``c``, its std
including the spread of the height under the identity distribution; its covariance
is :func:`~nesy_maniskill.perception.box_uncertainty.box_covariance` of those stds.

Relation probabilities over segments ``R = soft_relations(boxes)`` are carried to
the objects through the soft assignment ``Q`` (segments x objects)::

    P(rel(a, b)) = sum_{s != t} Q[s, a] Q[t, b] R[s, t] + (1 - sum_{s != t} Q[s, a] Q[t, b]) / 2

and ``P(Clear(a)) = sum_s Q[s, a] C[s] + (1 - sum_s Q[s, a]) / 2``: identity
uncertainty dilutes the evidence towards 0.5, and an object no segment explains is
unseen (0.5 everywhere, no estimate). Nothing here reads segmentation, poses or the env.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from nesy_maniskill.perception.base import Translator
from nesy_maniskill.perception.box_uncertainty import (
    BoxUncertaintyConfig,
    bottom_std,
    box_covariance,
)
from nesy_maniskill.perception.geometry import box_corners, convex_silhouette, project
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.rgbd.cloud import Cloud, CloudConfig, NoTableInView, build_cloud
from nesy_maniskill.perception.rgbd.features import N_FEATURES, segment_features
from nesy_maniskill.perception.rgbd.identity import MODEL_PATHS, IdentityModel, assign
from nesy_maniskill.perception.rgbd.measures import SegmentMeasure, measure_segments
from nesy_maniskill.perception.rgbd.pose_fit import PoseFit, PoseFitConfig, fit_segment
from nesy_maniskill.perception.rgbd.segments import SegmentConfig, segment
from nesy_maniskill.perception.sensing import SensorFrame
from nesy_maniskill.perception.soft_relations import BoxEstimates, soft_relations
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    ProbabilisticSymbolicState,
    uninformative_probs,
)


@dataclass(frozen=True)
class RGBDConfig(BoxUncertaintyConfig):
    """Settings of the ``rgbd`` translator (metres): the box-uncertainty settings of
    :class:`~nesy_maniskill.perception.box_uncertainty.BoxUncertaintyConfig` (its
    ``base_std`` floor a little wider, for the sensor's own segments and cloud), the
    cloud and segmentation, the identity models (one per catalogue looks: the YCB models'
    and the primitive stand-ins'), the identity assignment's ``miss_weight`` and the
    ``seen_mass`` of assignment an object needs to get an estimate; whether identified
    segments are ``fit`` with their catalogue models (``pose_fit`` its settings) and the
    weight ``fit_min_weight`` an object of a segment's identity distribution needs for its
    model to be tried."""

    base_std: float = 0.002
    cloud: CloudConfig = field(default_factory=CloudConfig)
    segments: SegmentConfig = field(default_factory=SegmentConfig)
    identity_path: str = str(MODEL_PATHS["ycb"])
    primitive_identity_path: str = str(MODEL_PATHS["primitive"])
    miss_weight: float = 0.1
    seen_mass: float = 0.5
    fit: bool = True
    pose_fit: PoseFitConfig = field(default_factory=PoseFitConfig)
    fit_min_weight: float = 0.2

    def __post_init__(self) -> None:
        super().__post_init__()
        if not isinstance(self.cloud, CloudConfig) or not isinstance(self.segments, SegmentConfig):
            raise TypeError("cloud must be a CloudConfig and segments a SegmentConfig")
        if not isinstance(self.pose_fit, PoseFitConfig) or not isinstance(self.fit, bool):
            raise TypeError("pose_fit must be a PoseFitConfig and fit a bool")
        if not (self.miss_weight > 0.0 and 0.0 < self.seen_mass < 1.0):
            raise ValueError("need miss_weight > 0 and 0 < seen_mass < 1")
        if not 0.0 < self.fit_min_weight <= 1.0:
            raise ValueError(f"fit_min_weight must lie in (0, 1], got {self.fit_min_weight!r}")


@dataclass(frozen=True, eq=False)
class Observation:
    """Everything the translator found in one frame (for inspection and training);
    ``cloud`` is None when no table was in view (then nothing was found)."""

    cloud: Cloud | None
    labels: np.ndarray  # (H, W) segment labels, 0: none
    segments: list[SegmentMeasure]
    features: np.ndarray  # (S, F)


def catalogue_sizes(frame: SensorFrame) -> tuple[np.ndarray, np.ndarray]:
    """Heights (N,) and footprints (N, 2: long, short) of the frame's objects."""
    heights = np.array([s.size[2] for s in frame.catalogue])
    footprints = np.array([sorted(s.size[:2], reverse=True) for s in frame.catalogue])
    return heights, footprints


def observe(frame: SensorFrame, config: RGBDConfig) -> Observation:
    """Cloud, segments, their measures and identity features of one frame."""
    fx = float(frame.intrinsics[0, 0])
    try:
        cloud = build_cloud(frame, config.cloud)
    except NoTableInView:  # e.g. a wrist view of the sky: nothing can be read
        return Observation(None, np.zeros(frame.shape, dtype=np.int32), [], np.zeros((0, N_FEATURES)))
    heights, footprints = catalogue_sizes(frame)
    labels, up = segment(cloud, frame.rgb, frame.depth, fx, heights, footprints, config.segments)
    segs = measure_segments(labels, up, cloud, frame.depth, fx, config.segments.up_cos)
    feats = np.array([segment_features(frame.rgb, m) for m in segs]).reshape(len(segs), N_FEATURES)
    return Observation(cloud, labels, segs, feats)


@register_translator("rgbd", config=RGBDConfig, description="sensors only: RANSAC table, clusters, identity classifier")
class RGBDTranslator(Translator):
    """RGB-D + calibration + robot kinematics + catalogue -> beliefs (see module doc)."""

    privileged = False

    def __init__(self, config: RGBDConfig = RGBDConfig()) -> None:
        self.config = config
        self.identities = {
            "ycb": IdentityModel.load(config.identity_path),
            "primitive": IdentityModel.load(config.primitive_identity_path),
        }

    def translate(self, frame: SensorFrame) -> ProbabilisticSymbolicState:
        if not isinstance(frame, SensorFrame):
            raise TypeError(f"rgbd is sensor-only and reads a SensorFrame, got {type(frame).__name__}")
        names = frame.object_names
        n = len(names)
        obs, q, boxes, extras = self.evidence(frame)
        probs = uninformative_probs(n)
        mass = q.sum(axis=0)
        if boxes is not None:
            pair_mass = np.outer(mass, mass) - q.T @ q
            for rel, r in soft_relations(boxes).items():
                if rel.arity == 1:
                    probs[rel] = q.T @ r + (1.0 - mass) * 0.5
                else:
                    r = np.where(np.eye(len(r), dtype=bool), 0.0, r)
                    p = q.T @ r @ q + (1.0 - pair_mass) * 0.5
                    probs[rel] = np.where(np.eye(n, dtype=bool), 0.0, np.clip(p, 0.0, 1.0))
        estimates = {}
        for j, name in enumerate(names):
            if mass[j] < self.config.seen_mass:
                continue
            s = int(np.argmax(q[:, j]))
            estimates[name] = ObjectEstimate(name, *extras[s])
        return ProbabilisticSymbolicState(names, probs, estimates)

    def identified(self, frame: SensorFrame) -> dict[str, np.ndarray]:
        """The (H, W) pixel mask of the segment each found object was identified with
        (its most probable segment, for objects given an estimate): what an identity
        accuracy is scored on."""
        obs, q = self._identify(frame)
        out = {}
        for j, name in enumerate(frame.object_names):
            if q.shape[0] and q[:, j].sum() >= self.config.seen_mass:
                out[name] = obs.labels == obs.segments[int(np.argmax(q[:, j]))].label
        return out

    def evidence(self, frame: SensorFrame) -> tuple[Observation, np.ndarray, BoxEstimates | None, list]:
        """What the relations are computed from: the observation, the soft assignment Q
        (segments x objects), the segment boxes (None without segments) and per segment
        the estimate's (centre, size, yaw, visibility, covariance). The learned baselines
        (:mod:`nesy_maniskill.perception.baselines`) read their object proposals here."""
        obs, q = self._identify(frame)
        boxes, extras = self._boxes(frame, obs, q)
        return obs, q, boxes, extras

    def _identify(self, frame: SensorFrame) -> tuple[Observation, np.ndarray]:
        """The frame's segments and their soft assignment Q (segments x objects)."""
        obs = observe(frame, self.config)
        models = tuple(s.model_id for s in frame.catalogue)
        if not obs.segments:
            return obs, np.zeros((0, len(models)))
        return obs, assign(self.identity(frame).probabilities(obs.features, models), self.config.miss_weight)

    def identity(self, frame: SensorFrame) -> IdentityModel:
        """The identity model for the looks the frame's catalogue says its objects have (a
        robot knows its object database, not which pixels are whose)."""
        looks = {s.looks for s in frame.catalogue} or {"ycb"}
        if len(looks) > 1:
            raise ValueError(f"the catalogue mixes looks {sorted(looks)}; rgbd has one identity model per looks")
        return self.identities[looks.pop()]

    def _boxes(self, frame: SensorFrame, obs: Observation, q: np.ndarray):
        """Segment boxes with stds (or None without segments) and, per segment, the
        estimate's world centre, size, yaw, visibility and covariance (see the module doc)."""
        if not obs.segments:
            return None, []
        heights, footprints = catalogue_sizes(frame)
        rows: list = [None] * len(obs.segments)
        extras: list = [None] * len(obs.segments)
        fitted_top: dict[int, tuple[float, float]] = {}  # segment label -> world top, std
        # bottom-up, so that each segment rests on the fitted top of the one below it
        for s in sorted(range(len(obs.segments)), key=lambda k: (obs.segments[k].support, obs.segments[k].low)):
            m = obs.segments[s]
            fitted = self._fit(frame, obs, m, q[s], fitted_top.get(m.support_label)) if self.config.fit else None
            if fitted is not None:
                fit = fitted[0]
                fitted_top[m.label] = (fit.position[2] + fit.size[2] / 2, float(np.sqrt(fit.covariance[2, 2])))
            rows[s], extras[s] = (
                self._fitted_box(frame, obs, m, q[s], heights, *fitted) if fitted is not None
                else self._measured_box(frame, obs, m, q[s], heights, footprints)
            )
        cols = list(zip(*rows, strict=True))
        boxes = BoxEstimates(
            centre_xy=np.array(cols[0]), extents=np.array(cols[1]), yaw=np.array(cols[2]),
            bottom=np.array(cols[3]), top=np.array(cols[4]), sigma_xy=np.array(cols[5]),
            sigma_top=np.array(cols[6]), sigma_bottom=np.array(cols[7]),
        )
        return boxes, extras

    def _fit(self, frame: SensorFrame, obs: Observation, m: SegmentMeasure, w: np.ndarray,
             support: tuple[float, float] | None) -> tuple[PoseFit, float] | None:
        """The best-scoring fit of the catalogue models the segment's identity
        distribution ``w`` names with at least ``fit_min_weight`` (the most probable
        first), resting on ``support`` (the fitted top of the segment below, world height
        and std; None: the measured support), and the identity's weight on the fitted
        model; None where none is named so strongly or no fit succeeds."""
        cfg = self.config
        weight: dict[str, float] = {}
        for j in np.argsort(-w):
            weight[frame.catalogue[j].model_id] = weight.get(frame.catalogue[j].model_id, 0.0) + float(w[j])
        best: PoseFit | None = None
        tried: set[str] = set()
        for j in np.argsort(-w):
            spec = frame.catalogue[j]
            if w[j] < cfg.fit_min_weight or spec.model_id in tried:
                continue
            tried.add(spec.model_id)
            fit = fit_segment(m, obs.cloud, frame, spec, cfg.pose_fit, support)
            if fit is not None and (best is None or fit.score > best.score):
                best = fit
        return None if best is None else (best, min(weight[best.model_id], 1.0))

    def _fitted_box(self, frame: SensorFrame, obs: Observation, m: SegmentMeasure, w: np.ndarray,
                    heights: np.ndarray, fit: PoseFit, c: float) -> tuple[tuple, tuple]:
        """A fitted segment's relation row and estimate (see the module doc)."""
        cfg = self.config
        cat = np.asarray(fit.size)
        # the measured footprint (long, short) along the model's axes
        seen = m.extents if cat[0] >= cat[1] else m.extents[::-1]
        footprint = c * cat[:2] + (1.0 - c) * np.asarray(seen)
        height = c * cat[2] + (1.0 - c) * max(m.height, m.px)
        size = np.array([*footprint, height])
        centre = np.asarray(fit.position)
        z0 = float(obs.cloud.table_z(centre[:2]))
        bottom, top = centre[2] - z0 - height / 2, centre[2] - z0 + height / 2
        real = float(w.sum())
        h_mean = float(w @ heights / real) if real > 1e-9 else height
        h_spread = float(np.sqrt(max(w @ (heights - h_mean) ** 2 / real, 0.0))) if real > 1e-9 else 0.0
        cov = np.array(fit.covariance)
        cov[3, 3] = min(cov[3, 3], np.pi**2 / 12)  # yaw modulo pi: no less known than a uniform turn
        blend_xy = 0.5 * (1.0 - c) * float(np.max(np.abs(np.asarray(seen) - cat[:2])))
        sigma_xy = float(np.hypot(np.sqrt((cov[0, 0] + cov[1, 1]) / 2), blend_xy))
        sigma_z = float(np.hypot(np.sqrt(cov[2, 2]), 0.5 * h_spread))
        sigma_h = max(float(np.hypot(sigma_z, 0.5 * (1.0 - c) * abs(m.height - cat[2]))), cfg.base_std)
        vis = self._visibility(frame, m, centre, size, fit.yaw)
        row = (centre[:2], footprint, fit.yaw, bottom, top, max(sigma_xy, cfg.base_std), sigma_h, sigma_h)
        extra = (tuple(float(v) for v in centre), tuple(float(v) for v in size), float(fit.yaw), vis, cov)
        return row, extra

    def _measured_box(self, frame: SensorFrame, obs: Observation, m: SegmentMeasure, w: np.ndarray,
                      heights: np.ndarray, footprints: np.ndarray) -> tuple[tuple, tuple]:
        """A segment's box drawn around its points (see the module doc)."""
        cfg = self.config
        real = float(w.sum())
        conf = float(w.max()) if real > 0 else 0.0
        h_mean = float(w @ heights / real) if real > 1e-9 else m.height
        h_std = float(np.sqrt(max(w @ (heights - h_mean) ** 2 / real, 0.0))) if real > 1e-9 else 0.0
        best = int(np.argmax(w)) if len(w) else 0
        gap = m.low - m.support
        snap = cfg.snaps(gap, m.low_occluded)
        if snap:
            bottom, bridged = m.support, max(gap, 0.0)
        else:
            bottom = (1 - conf) * m.low + conf * max(m.support, m.top - heights[best])
            bridged = abs(m.low - bottom)
        ext = np.maximum(m.extents, conf * footprints[best]) if len(w) else m.extents
        height = max(m.top - bottom, m.px)
        meas = cfg.measurement_std(m.px, obs.cloud.sigma_depth, m.n_pixels)
        z0 = float(obs.cloud.table_z(m.centre_xy))
        centre = np.array([*m.centre_xy, z0 + bottom + height / 2])
        size = np.array([ext[0], ext[1], height])
        vis = self._visibility(frame, m, centre, size, m.yaw)
        sigma_xy = cfg.position_std(meas, vis, ext[0], m.truncated)
        # a bottom pulled towards the identity's height is as unsure as that height
        sigma_bottom = float(np.hypot(bottom_std(meas, bridged), 0.0 if snap else conf * h_std))
        row = (m.centre_xy, ext, m.yaw, bottom, m.top, sigma_xy, meas, sigma_bottom)
        cov = box_covariance(sigma_xy, meas, sigma_bottom, float(ext[0]), centre[:2] - frame.cam2world[:2, 3],
                             cfg.far_side_std * float(ext[0] + ext[1]) / 2)
        extra = (tuple(float(v) for v in centre), tuple(float(v) for v in size), float(m.yaw), vis, cov)
        return row, extra

    @staticmethod
    def _visibility(frame: SensorFrame, m: SegmentMeasure, centre: np.ndarray, size: np.ndarray, yaw: float) -> float:
        """The segment's pixels over the estimated box's silhouette, at most the share
        of its outline not hidden."""
        uv, _ = project(box_corners(centre, size, yaw), frame.intrinsics, frame.world2cam)
        _, area = convex_silhouette(uv, frame.shape)
        return float(max(min(1.0 - m.occluded, m.n_pixels / area if area > 0 else 1.0), 0.0))
