"""Standalone script, run by `spd bench retarget` in a *separate* Python that has dex-retargeting installed.

    <dex python> dex_baseline.py HAND.urdf TARGETS.npz OUT.npz

TARGETS.npz: `targets_m` (T, 5, 3) fingertip targets in the palm frame, `link_names` (5,), `joint_names` (22,).
OUT.npz: `q_rad` (T, 22) in `joint_names` order, `tick_s` (T,) per-call wall time of `retarget`,
`tick_cpu_s` (T,) its thread CPU time (torch is held to one thread so that this counts all of it).
It imports only numpy and dex_retargeting (never spd_retarget), so it runs in a throwaway venv.
"""

from __future__ import annotations

import sys
import time


def main(argv: list[str]) -> int:
    import numpy as np
    import torch
    from dex_retargeting.retargeting_config import RetargetingConfig

    torch.set_num_threads(1)

    urdf_path, targets_path, out_path = argv
    data = np.load(targets_path)
    targets = data["targets_m"]
    link_names = [str(n) for n in data["link_names"]]
    joint_names = [str(n) for n in data["joint_names"]]
    config = RetargetingConfig(
        type="position",
        urdf_path=urdf_path,
        target_link_names=link_names,
        target_link_human_indices=np.arange(len(link_names)),
        low_pass_alpha=-1.0,  # no filter: compare the optimiser alone
    )
    retargeting = config.build()
    names = retargeting.optimizer.robot.dof_joint_names
    order = [names.index(n) for n in joint_names]
    q = np.zeros((len(targets), len(joint_names)))
    tick_s = np.zeros(len(targets))
    tick_cpu_s = np.zeros(len(targets))
    for t, target in enumerate(targets):
        c0, t0 = time.thread_time(), time.perf_counter()
        qpos = retargeting.retarget(target)
        tick_s[t] = time.perf_counter() - t0
        tick_cpu_s[t] = time.thread_time() - c0
        q[t] = qpos[order]
    np.savez(out_path, q_rad=q, tick_s=tick_s, tick_cpu_s=tick_cpu_s)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
