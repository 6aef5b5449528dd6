"""The default translator: geometry from depth and instance segmentation, no training.

Per object, the pixels of its segment are back-projected into a world-frame point
cloud, from which it estimates an upright box:

* top: the median height of the points near the highest ones (the top face);
* footprint and yaw: the minimum-area rectangle of the top-down points, with robust
  percentile extents, widened by the half pixel that pixel-centre sampling loses at
  each edge;
* bottom: the camera sees an object's bottom edge only when nothing stands in front
  of it. Objects rest on the table or on another object, so the lowest visible point
  is snapped down to the highest support surface under the object (the table height
  or another object's top) when it is within ``snap_tol`` of it, or when the object's
  lower outline is hidden by a nearer object. Otherwise (e.g. it is held) the lowest
  visible point is the bottom.

Evidence quality is measured, not assumed: the depth noise from second differences
of the depth image, the pixel footprint at the object's distance, the share of the
outline bordered by nearer objects (or cut by the image border) and the visibility,
visible pixels over those expected from the projection of the estimated box. These
set the std of every coordinate (:mod:`~nesy_maniskill.perception.box_uncertainty`, the
model the ``rgbd`` translator shares), and :mod:`~nesy_maniskill.perception.soft_relations`
turns box margins with stds into probabilities. Objects with fewer than
``min_pixels`` pixels are unseen: every atom about them is 0.5 and they get no estimate.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
from scipy import ndimage

from nesy_maniskill.perception.base import PerceptionFrame, Translator
from nesy_maniskill.perception.box_uncertainty import (
    BoxUncertaintyConfig,
    bottom_std,
    box_covariance,
)
from nesy_maniskill.perception.geometry import (
    backproject_pixels,
    box_corners,
    convex_silhouette,
    depth_noise_std,
    oriented_footprint,
    pixel_heights,
    project,
)
from nesy_maniskill.perception.registry import register_translator
from nesy_maniskill.perception.soft_relations import BoxEstimates, soft_relations
from nesy_maniskill.symbolic.atoms import (
    ObjectEstimate,
    ProbabilisticSymbolicState,
    uninformative_probs,
)

_SHIFTS = ((0, 1), (0, -1), (1, 0), (-1, 0))  # 4-neighbourhood, (row, column)


@dataclass(frozen=True)
class GeometricConfig(BoxUncertaintyConfig):
    """Settings of the geometric translator (lengths in metres): the box-uncertainty
    settings of :class:`~nesy_maniskill.perception.box_uncertainty.BoxUncertaintyConfig`,
    and how boxes are measured: the ``table_height``, the ``min_pixels`` an object needs
    to be seen, and the percentiles that make its extents robust to stray pixels."""

    table_height: float = 0.0
    min_pixels: int = 10
    lo_percentile: float = 1.0
    hi_percentile: float = 99.0

    def __post_init__(self) -> None:
        super().__post_init__()
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not np.isfinite(v):
                raise ValueError(f"{f.name} must be a finite number, got {v!r}")
        if not isinstance(self.min_pixels, int) or self.min_pixels < 1:
            raise ValueError(f"min_pixels must be an integer >= 1, got {self.min_pixels!r}")
        if not 0.0 <= self.lo_percentile < self.hi_percentile <= 100.0:
            raise ValueError(
                "need 0 <= lo_percentile < hi_percentile <= 100, got "
                f"{self.lo_percentile}, {self.hi_percentile}"
            )


@dataclass(frozen=True)
class ObjectObservation:
    """Everything the geometric translator measured about one seen object."""

    name: str
    n_pixels: int
    centre: tuple[float, float, float]
    size: tuple[float, float, float]  # long side, short side, height
    yaw: float
    bottom: float
    top: float
    support: str | None  # object or "table" the bottom was snapped to; None if floating
    bridged_gap: float  # how far the bottom was moved down to its support
    visibility: float
    occluded: float  # share of the outline bordered by nearer objects or the image border
    truncated: float  # share of the outline on the image border
    sigma_xy: float
    sigma_top: float
    sigma_bottom: float


@register_translator(
    "geometric",
    config=GeometricConfig,
    description="depth + simulator segmentation geometry (default; privileged)",
)
class GeometricTranslator(Translator):
    """Depth + segmentation -> boxes with stds -> soft geometric relation tests.

    A PRIVILEGED reference (``privileged = True``): it takes from the simulator which
    pixels belong to which named object (the segmentation and its ids), which no real
    sensor gives. ``rgbd`` is its sensor-only counterpart.
    """

    reads_simulator = False
    privileged = True

    def __init__(self, config: GeometricConfig = GeometricConfig()) -> None:
        self.config = config

    def translate(self, frame: PerceptionFrame) -> ProbabilisticSymbolicState:
        observations = self.observe(frame)
        names = frame.object_names
        n = len(names)
        camera = frame.cam2world[:3, 3]
        seen = np.array([o in observations for o in names], dtype=bool)
        probs = uninformative_probs(n)
        if seen.any():
            obs = [observations[o] for o in names if o in observations]
            boxes = BoxEstimates(
                centre_xy=np.array([o.centre[:2] for o in obs]),
                extents=np.array([o.size[:2] for o in obs]),
                yaw=np.array([o.yaw for o in obs]),
                bottom=np.array([o.bottom for o in obs]),
                top=np.array([o.top for o in obs]),
                sigma_xy=np.array([o.sigma_xy for o in obs]),
                sigma_top=np.array([o.sigma_top for o in obs]),
                sigma_bottom=np.array([o.sigma_bottom for o in obs]),
            )
            idx = np.flatnonzero(seen)
            for rel, p in soft_relations(boxes).items():
                if rel.arity == 1:
                    probs[rel][idx] = p
                else:
                    probs[rel][np.ix_(idx, idx)] = p
        estimates = {
            o.name: ObjectEstimate(
                o.name, o.centre, o.size, o.yaw, o.visibility,
                box_covariance(o.sigma_xy, o.sigma_top, o.sigma_bottom, o.size[0],
                               np.asarray(o.centre[:2]) - camera[:2],
                               self.config.far_side_std * (o.size[0] + o.size[1]) / 2),
            )
            for o in observations.values()
        }
        return ProbabilisticSymbolicState(names, probs, estimates)

    # ------------------------------------------------------------------ measuring
    def observe(self, frame: PerceptionFrame) -> dict[str, ObjectObservation]:
        """Measure every object with at least ``min_pixels`` valid pixels."""
        cfg = self.config
        depth, seg = frame.depth, frame.segmentation
        valid = depth > 0
        heights = pixel_heights(depth, frame.intrinsics, frame.cam2world)
        sigma_d = depth_noise_std(depth, seg, np.asarray(frame.seg_ids))
        images = _Images.of(frame, heights, cfg.table_height + 0.005 + 3 * sigma_d)
        world2cam = frame.world2cam
        fx = float(frame.intrinsics[0, 0])
        ids = [i for i in frame.seg_ids if i > 0]
        boxes = ndimage.find_objects(np.where(seg > 0, seg, 0), max_label=max(ids, default=0))

        raw: dict[str, dict] = {}
        for name, sid in zip(frame.object_names, frame.seg_ids, strict=True):
            box = boxes[sid - 1] if 0 < sid <= len(boxes) else None
            if box is None:
                continue
            own = seg[box] == sid
            mask = own & valid[box]
            count = int(mask.sum())
            if count < cfg.min_pixels:
                continue
            rows, cols = np.nonzero(mask)
            dists = depth[box][mask]
            pts = backproject_pixels(
                rows + box[0].start, cols + box[1].start, dists, frame.intrinsics, frame.cam2world
            )
            zs = pts[:, 2]
            z_low, z_hi = np.percentile(zs, [cfg.lo_percentile, cfg.hi_percentile])
            band = max(0.004, 4 * sigma_d)
            top = float(np.median(zs[zs >= z_hi - band]))
            px = float(np.median(dists)) / fx  # metres per pixel at the object
            centre_xy, ext, yaw = oriented_footprint(
                pts[:, :2], cfg.lo_percentile, cfg.hi_percentile
            )
            ext = ext + px  # the outermost pixel centres lie half a pixel inside each edge
            occluded, truncated, low_occluded = images.outline_occlusion(
                own, box, float(z_low), sigma_d
            )
            raw[name] = dict(
                sid=sid,
                count=count,
                top=top,
                z_low=float(z_low),
                px=px,
                far=float(dists.max()),
                centre_xy=centre_xy,
                ext=ext,
                yaw=yaw,
                occluded=occluded,
                truncated=truncated,
                low_occluded=low_occluded,
            )

        out: dict[str, ObjectObservation] = {}
        for name, r in raw.items():
            support, support_top = self._support(name, r, raw, sigma_d)
            gap = r["z_low"] - support_top
            snap = cfg.snaps(gap, r["low_occluded"])
            bottom = support_top if snap else r["z_low"]
            bridged = max(gap, 0.0) if snap else 0.0
            size = np.array([r["ext"][0], r["ext"][1], max(r["top"] - bottom, r["px"])])
            centre = np.array([*r["centre_xy"], (bottom + r["top"]) / 2])
            uv, _ = project(box_corners(centre, size, r["yaw"]), frame.intrinsics, world2cam)
            # an outline bordered by occluders (or the image border) hides an unknown part
            # that the estimated box, built from what is seen, cannot include
            visibility = min(
                images.visibility(uv, r["sid"], r["count"], r["far"] + 0.01, bottom),
                1.0 - r["occluded"],
            )
            meas = cfg.measurement_std(r["px"], sigma_d, r["count"])
            sigma_xy = cfg.position_std(meas, visibility, size[0], r["truncated"])
            sigma_bottom = bottom_std(meas, bridged)
            out[name] = ObjectObservation(
                name=name,
                n_pixels=r["count"],
                centre=tuple(float(v) for v in centre),
                size=tuple(float(v) for v in size),
                yaw=float(r["yaw"]),
                bottom=float(bottom),
                top=float(r["top"]),
                support=support if snap else None,
                bridged_gap=float(bridged),
                visibility=float(visibility),
                occluded=float(r["occluded"]),
                truncated=float(r["truncated"]),
                sigma_xy=sigma_xy,
                sigma_top=float(meas),
                sigma_bottom=sigma_bottom,
            )
        return out

    def _support(
        self, name: str, r: dict, raw: dict[str, dict], sigma_d: float
    ) -> tuple[str, float]:
        """The highest surface under the object's footprint below its lowest point."""
        best, best_top = "table", self.config.table_height
        c, half = r["centre_xy"], r["ext"] / 2
        for other, q in raw.items():
            if other == name:
                continue
            if q["top"] > r["z_low"] + 0.01 + 2 * sigma_d or q["top"] <= best_top:
                continue
            # resting on q needs the object's centre over q's rectangle, grown by half the
            # object's short side (a top overhanging its support by more would tip over)
            axes = np.array(
                [[np.cos(q["yaw"]), np.sin(q["yaw"])], [-np.sin(q["yaw"]), np.cos(q["yaw"])]]
            )
            local = np.abs(axes @ (c - q["centre_xy"]))
            if np.all(local <= q["ext"] / 2 + half.min()):
                best, best_top = other, q["top"]
        return best, best_top


@dataclass(frozen=True, eq=False)
class _Images:
    """One frame's per-pixel arrays, padded by one pixel so crops may reach past the border.

    ``depth`` is +inf and ``z`` (world height) -inf where there is no depth;
    ``foreground`` marks valid pixels above the table (objects, robot: what can occlude);
    ``inside`` is False on the padding, i.e. outside the image.
    """

    seg: np.ndarray
    valid: np.ndarray
    depth: np.ndarray
    z: np.ndarray
    foreground: np.ndarray
    inside: np.ndarray

    @classmethod
    def of(cls, frame: PerceptionFrame, heights: np.ndarray, foreground_above: float) -> _Images:
        valid = frame.depth > 0
        zf = heights

        def pad(a: np.ndarray, fill) -> np.ndarray:
            return np.pad(a, 1, constant_values=fill)

        return cls(
            seg=pad(frame.segmentation, -1),
            valid=pad(valid, False),
            depth=pad(np.where(valid, frame.depth, np.inf), np.inf),
            z=pad(zf, -np.inf),
            foreground=pad(valid & (zf > foreground_above), False),
            inside=pad(np.ones_like(valid), False),
        )

    def outline_occlusion(
        self, own: np.ndarray, box: tuple[slice, slice], z_low: float, sigma_d: float
    ) -> tuple[float, float, float]:
        """Shares of the outline occluded, cut by the image border, and occluded along
        the lowest 1.5 cm.

        ``own`` is the object's segment within the image region ``box``. An outline
        pixel is occluded when a 4-neighbour outside the object is a nearer foreground
        pixel standing higher than the object's lowest visible point (the height test
        keeps the surface it rests on from counting), or lies outside the image.
        Neighbours without depth decide nothing.
        """
        # the box plus a one-pixel frame, in padded coordinates
        sl = (slice(box[0].start, box[0].stop + 2), slice(box[1].start, box[1].stop + 2))
        o = np.pad(own, 1)
        v, d, zz = self.valid[sl], self.depth[sl], self.z[sl]
        fg, inside = self.foreground[sl], self.inside[sl]
        c = (slice(1, -1), slice(1, -1))
        me = o[c] & v[c]
        outline = np.zeros_like(me)
        occluded = np.zeros_like(me)
        truncated = np.zeros_like(me)
        margin = 0.01 + 3 * sigma_d
        for dr, dc in _SHIFTS:
            nb = (slice(1 + dr, o.shape[0] - 1 + dr), slice(1 + dc, o.shape[1] - 1 + dc))
            other = ~o[nb]
            off = ~inside[nb]
            blocker = fg[nb] & (d[nb] < d[c] - margin) & (zz[nb] > z_low + 0.01)
            outline |= me & other & (v[nb] | off)
            occluded |= me & other & (blocker | off)
            truncated |= me & off
        n_outline = int(outline.sum())
        if n_outline == 0:
            return 0.0, 0.0, 0.0
        low = zz[c] <= z_low + 0.015
        n_low = int((outline & low).sum())
        share = float(occluded.sum()) / n_outline
        cut = float(truncated.sum()) / n_outline
        low_share = float((occluded & low).sum()) / n_low if n_low else 0.0
        return share, cut, low_share

    def visibility(self, uv: np.ndarray, sid: int, count: int, far: float, bottom: float) -> float:
        """Visible pixels over those of the estimated box's silhouette ``uv`` not
        accounted for by something farther away (background showing through a loose
        silhouette is not occlusion); the part cut off by the image border is hidden."""
        h, w = self.seg.shape[0] - 2, self.seg.shape[1] - 2
        sil, area = convex_silhouette(uv, (h, w))
        rows, cols = np.nonzero(sil)
        if len(rows) == 0:
            return float(min(1.0, count / area)) if area > count else 1.0
        sl_img = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
        sl = (slice(rows.min() + 1, rows.max() + 2), slice(cols.min() + 1, cols.max() + 2))
        hidden = (
            sil[sl_img]
            & self.foreground[sl]
            & (self.seg[sl] != sid)
            & (self.depth[sl] < far)
            & (self.z[sl] > bottom + 0.01)
        )
        off_image = max(0.0, area - float(sil.sum()))
        return float(min(1.0, count / (count + float(hidden.sum()) + off_image)))
