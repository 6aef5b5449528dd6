"""``nesy-maniskill demo``: render one episode's scene and print its goal and true symbols.

The PNG goes to ``runs/demo/<task>-<robot>-seed<N>.png`` (beside the other outputs a
run leaves, not into the working directory) unless ``--out`` says otherwise; the last
line printed says where it went.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from nesy_maniskill.errors import UserError
from nesy_maniskill.jobs.cli import plain
from nesy_maniskill.registration import TASKS


def figure(human: np.ndarray, rgb: np.ndarray, seg: np.ndarray, labels: Mapping[str, int],
           title: str, camera: str) -> Any:
    """The demo's figure: the render camera, ``camera``'s RGB and its labelled segmentation.

    Constrained layout places the (two-line) suptitle above the panel titles instead of
    over them, whatever the goal's length.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(15, 5.6), layout="constrained")
    axes[0].imshow(human)
    axes[0].set_title("render camera")
    axes[1].imshow(rgb)
    axes[1].set_title(f"{camera} (RGB)")
    axes[2].imshow(seg, cmap="tab20", interpolation="nearest")
    for name, sid in labels.items():
        ys, xs = (seg == sid).nonzero()
        if len(xs):
            axes[2].text(xs.mean(), ys.mean(), name, color="white", ha="center", fontsize=9, weight="bold")
    axes[2].set_title("segmentation")
    for ax in axes:
        ax.axis("off")
    fig.suptitle(title)
    return fig


DEMO_DIR = Path("runs") / "demo"


def default_out(task: str, robot: str, seed: int) -> Path:
    """Where the demo's PNG goes without ``--out``."""
    return DEMO_DIR / f"{task}-{robot}-seed{seed}.png"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="nesy-maniskill demo", description=plain(__doc__.split("\n\n")[0]))
    parser.add_argument("--task", default="simple_stack", choices=list(TASKS))
    parser.add_argument("--robot", default="panda", choices=["panda", "panda_wristcam", "ur5"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--object-set", default="auto", choices=["auto", "ycb", "primitive"])
    parser.add_argument("--num-objects", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="PNG path (default: runs/demo/<task>-<robot>-seed<N>.png)")
    args = parser.parse_args(argv)

    import matplotlib.pyplot as plt

    from nesy_maniskill.tasks.capture import SCENE_CAMERA
    from nesy_maniskill.tasks.config import EnvConfig, make_env
    from nesy_maniskill.tasks.scenes import check_num_objects

    if args.num_objects is not None:
        try:
            check_num_objects(args.num_objects)
        except ValueError as e:
            raise UserError(f"--num-objects: {e}") from None
    out = args.out or default_out(args.task, args.robot, args.seed)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {out}: cannot make its folder ({e.strerror or e})") from None
    try:
        env = make_env(
            EnvConfig(task=args.task, robot=args.robot, object_set=args.object_set, num_objects=args.num_objects),
            obs_mode="none", render_mode="rgb_array",
        )
    except (ValueError, FileNotFoundError) as e:  # the env's checks of its options
        raise UserError(str(e)) from None
    env.reset(seed=args.seed)
    base = env.unwrapped
    scene = base.capture([SCENE_CAMERA])[SCENE_CAMERA]
    human = env.render()[0].cpu().numpy()
    goal = ", ".join(map(str, base.goal))
    fig = figure(
        human, scene.rgb, scene.segmentation,
        base.object_segmentation_ids(),
        f"{args.task} / {args.robot} / seed {args.seed} / {base.object_set} objects\ngoal: {goal}",
        SCENE_CAMERA,
    )
    fig.savefig(out, dpi=80)
    plt.close(fig)

    print(f"task {args.task}  robot {args.robot}  seed {args.seed}  objects {base.object_set}")
    for o in base.layout.objects:
        on = f" on {o.support}" if o.support else ""
        print(f"  {o.name}: {o.spec.model_id}{on}")
    print(f"goal: {goal}")
    print("true symbolic state:")
    for atom in base.symbolic_state():
        print(f"  {atom}")
    print(f"wrote {out}")
    env.close()
    return 0
