"""``nesy-maniskill demo``: render one episode's scene and print its goal and true symbols."""

from __future__ import annotations

import argparse
from pathlib import Path


def main(argv: list[str] | None = None) -> int:
    from nesy_maniskill.tasks.stacking import TASKS

    parser = argparse.ArgumentParser(prog="nesy-maniskill demo", description=__doc__)
    parser.add_argument("--task", default="simple_stack", choices=list(TASKS))
    parser.add_argument("--robot", default="panda", choices=["panda", "panda_wristcam", "ur5"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--object-set", default="auto", choices=["auto", "ycb", "primitive"])
    parser.add_argument("--num-objects", type=int, default=None)
    parser.add_argument("--out", type=Path, default=None, help="PNG path (default: demo_<task>_<robot>_<seed>.png)")
    args = parser.parse_args(argv)

    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import nesy_maniskill  # noqa: F401  (registers the envs)
    from nesy_maniskill.tasks.base import SCENE_CAMERA

    env = gym.make(
        TASKS[args.task], robot_uids=args.robot, obs_mode="none", render_mode="rgb_array",
        object_set=args.object_set, num_objects=args.num_objects,
    )
    env.reset(seed=args.seed)
    base = env.unwrapped
    scene = base.capture([SCENE_CAMERA])[SCENE_CAMERA]
    human = env.render()[0].cpu().numpy()
    out = args.out or Path(f"demo_{args.task}_{args.robot}_{args.seed}.png")
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))
    axes[0].imshow(human)
    axes[0].set_title("render camera")
    axes[1].imshow(scene.rgb)
    axes[1].set_title(f"{SCENE_CAMERA} (RGB)")
    seg = scene.segmentation
    axes[2].imshow(seg, cmap="tab20", interpolation="nearest")
    for name, sid in base.object_segmentation_ids().items():
        ys, xs = (seg == sid).nonzero()
        if len(xs):
            axes[2].text(xs.mean(), ys.mean(), name, color="white", ha="center", fontsize=9, weight="bold")
    axes[2].set_title("segmentation")
    for ax in axes:
        ax.axis("off")
    goal = ", ".join(map(str, base.goal))
    fig.suptitle(f"{args.task} / {args.robot} / seed {args.seed} / {base.object_set} - goal: {goal}")
    fig.tight_layout()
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
