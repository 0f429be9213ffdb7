"""How many of the evaluation's gap worlds leave the object standing when nothing touches
it: each trial world (``eval.config.trial_worlds``, ``trial_placements``) is simulated
for ``--seconds`` with the arm at home, and the object's tilt and drift are read.

    python benchmarks/gap_at_rest.py --objects procedural:4 [--directions 3 --trials 5]
    python benchmarks/gap_at_rest.py --objects ../shared/objects/contactdb

A world in which the object falls over or rolls away by itself is one no method can
pass: its failures are the world's, not the push's.
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

import mujoco
import numpy as np


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--objects", required=True)
    p.add_argument("--directions", type=int, default=3)
    p.add_argument("--trials", type=int, default=5)
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workdir", default="/tmp/dexnoma-gap-at-rest", help="procedural meshes")
    args = p.parse_args(argv)

    from conditions import conditions

    from dexnoma.data.units import list_objects
    from dexnoma.eval.config import ProtocolConfig, trial_placements, trial_worlds
    from dexnoma.objects.decompose import convex_decomposition
    from dexnoma.objects.load import load_object
    from dexnoma.planning.execute import reset_arm_scene
    from dexnoma.planning.push import PushJobConfig
    from dexnoma.planning.robot import build_arm_scene
    from dexnoma.sim.reality import RealityGap, perturbed_scene
    from dexnoma.sim.trial import tilt_deg

    print(conditions())
    config = ProtocolConfig(
        reality=RealityGap("gap"), directions=args.directions, trials=args.trials,
        seed=args.seed,
    )  # fmt: skip
    base = PushJobConfig()
    t0 = time.perf_counter()
    counts: collections.Counter = collections.Counter()
    per_object = []
    for entry in list_objects(args.objects, Path(args.workdir), seed=args.seed):
        mesh, _ = load_object(entry.path)
        scene = build_arm_scene(mesh, list(convex_decomposition(mesh).parts), base.arm, base.scene)
        falls = 0
        for d in range(args.directions):
            for world, placement in zip(
                trial_worlds(config, entry.object_id, d),
                trial_placements(config, entry.object_id, d),
                strict=True,
            ):
                s = perturbed_scene(scene, world)
                data = mujoco.MjData(s.model)
                hand = np.zeros(len(s.finger_qpos))
                reset_arm_scene(s, data, np.asarray(base.arm.home), hand, placement.qpos())
                for _ in range(int(round(args.seconds / s.model.opt.timestep))):
                    mujoco.mj_step(s.model, data)
                o = s.object_qpos
                tilt = tilt_deg(data.qpos[o + 3 : o + 7])
                drift = float(np.hypot(*(data.qpos[o : o + 2] - placement.qpos()[:2])))
                kind = "toppled" if tilt > 45 else "moved" if drift > 0.03 else "at rest"
                counts[kind] += 1
                falls += kind != "at rest"
        per_object.append((entry.object_id, [round(float(e), 3) for e in mesh.extents], falls))
    total = sum(counts.values())
    print(f"{total} trial worlds of {len(per_object)} objects, {args.seconds} s untouched, "
          f"{time.perf_counter() - t0:.0f} s")  # fmt: skip
    for kind in ("at rest", "toppled", "moved"):
        print(f"  {kind}: {counts[kind]} ({100 * counts[kind] / max(total, 1):.1f} %)")
    worst = [o for o in per_object if o[2]]
    print(f"objects with a world that fails untouched: {len(worst)}")
    for oid, extents, falls in sorted(worst, key=lambda o: -o[2]):
        print(f"  {oid} {extents}: {falls}/{args.directions * args.trials}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
