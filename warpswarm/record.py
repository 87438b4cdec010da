# SPDX-License-Identifier: Apache-2.0
"""Watch a swarm: record a rollout to a USD file (Newton's ``ViewerUSD``, opens in usdview) and/or a top-down PNG
of the scene with spawns, goals and robot tracks.

``python -m warpswarm.record --scene circular_fence --n 24 --seconds 5 --usd out.usda --png out.png``
records robots driven by the navigation + locomotion policies when checkpoints are given (``--nav``, ``--loco``),
by a baseline or reference controller walked by the locomotion policy (``--controller NAME``, one of
:data:`warpswarm.baselines.CONTROLLERS`), else robots holding their stance (a quick way to inspect a scene's spawns
and geometry).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np


class Recorder:
    """Collects per-frame robot positions and, optionally, streams Newton states into a USD file.

    Args:
        world: the :class:`warpswarm.world.SwarmWorld` to record.
        usd_path: output ``.usda``/``.usd`` path, or ``None`` for tracks only.
        fps: frames per second written to the USD time line (the world steps at 60 Hz; every
            ``60 // fps``-th frame is written).
        max_frames: capacity of the USD time line.
    """

    def __init__(self, world, usd_path: str | None = None, fps: int = 30, max_frames: int = 3600):
        self.world = world
        self.every = max(1, round(60 / fps))
        self.tracks: list[np.ndarray] = []
        self._frame = 0
        self._viewer = None
        self._usd_path = usd_path
        if usd_path is not None:
            import newton.viewer

            Path(usd_path).parent.mkdir(parents=True, exist_ok=True)
            self._tmp = f"{usd_path}.partial.usda"
            self._viewer = newton.viewer.ViewerUSD(self._tmp, fps=fps, up_axis="Z", num_frames=max_frames)
            self._viewer.set_model(world.model)

    def capture(self) -> None:
        """Record the world's current frame (call once per :meth:`SwarmWorld.step`)."""
        if self._frame % self.every == 0:
            self.tracks.append(self.world.robot_state.pos.numpy()[:, :2].copy())
            if self._viewer is not None:
                self._viewer.begin_frame(self.world.sim_time)
                self._viewer.log_state(self.world.state)
                self._viewer.end_frame()
        self._frame += 1

    def close(self) -> None:
        """Finish the USD file (written to a temporary name, renamed when complete so no half file is left)."""
        if self._viewer is not None:
            self._viewer.close()
            os.replace(self._tmp, self._usd_path)
            self._viewer = None

    def track_array(self) -> np.ndarray:
        """[T, n_robots, 2] robot positions [m] in their environment frames."""
        return np.asarray(self.tracks) if self.tracks else np.zeros((0, self.world.n_robots, 2))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m warpswarm.record", allow_abbrev=False, description=__doc__)
    parser.add_argument("--scene", required=True, help="scene name (python -m warpswarm.scenes list) or .usda path")
    parser.add_argument("--n", type=int, default=None, help="robots (default: the scene's default count)")
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--usd", default=None, help="write the rollout to this USD file")
    parser.add_argument("--png", default=None, help="write a top-down PNG with tracks")
    method = parser.add_mutually_exclusive_group()
    method.add_argument("--nav", default=None, help="navigation checkpoint (default: stance only)")
    method.add_argument("--controller", default=None,
                        help="drive the robots by this baseline or reference controller instead (train/eval.py's "
                             "--controller names), walked by the locomotion policy")
    parser.add_argument("--loco", default=None, help="locomotion checkpoint (default with --nav or --controller: "
                                                     "the committed one)")
    parser.add_argument("--device", default=None)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.usd is None and args.png is None:
        parser.error("give --usd and/or --png")
    from warpswarm.baselines import check_controller_name

    if args.controller is not None:
        try:
            check_controller_name(args.controller)
        except ValueError as e:
            parser.error(str(e))

    import warp as wp

    wp.config.quiet = True
    from warpswarm.scenes import SceneError, find_scene
    from warpswarm.scenes.usd import load_scene
    from warpswarm.world import CONTROL_DT, SwarmWorld, WorldError

    try:
        scene = load_scene(find_scene(args.scene))
        n = args.n or scene.default_robots
        world = SwarmWorld(scene, robots_per_env=n, device=args.device, seed=args.seed)
    except (SceneError, WorldError, FileNotFoundError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    from warpswarm.runs import RunError

    driver = None
    try:
        if args.controller:
            from warpswarm.baselines import ControllerDriver, make_controller
            from warpswarm.checkpoints import load_loco_policy

            driver = ControllerDriver(world, make_controller(args.controller, world), loco=load_loco_policy(args.loco))
        elif args.nav or args.loco:
            from warpswarm.rollout import PolicyDriver

            driver = PolicyDriver.from_checkpoints(world, nav=args.nav, loco=args.loco)
    except (FileNotFoundError, RunError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    rec = Recorder(world, args.usd)
    frames = int(round(args.seconds / CONTROL_DT))
    from tqdm import tqdm

    for _ in tqdm(range(frames), desc="recording", unit="frame"):
        if driver is not None:
            driver.act()
        world.step()
        rec.capture()
    rec.close()
    if args.png:
        from warpswarm.scenes.plot import plot_scene

        plot_scene(scene, args.png, episode=world.episodes[0], tracks=rec.track_array()[:, :n])
        print(f"wrote {args.png}")
    if args.usd:
        print(f"wrote {args.usd} (open with usdview)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
