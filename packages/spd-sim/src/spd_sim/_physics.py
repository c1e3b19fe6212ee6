"""Physics options of every SPD model, set once on the assembled spec."""

from __future__ import annotations

import dataclasses

import mujoco

from spd_sim.rates import SIM_DT_S


@dataclasses.dataclass(frozen=True)
class PhysicsOptions:
    """MuJoCo solver settings. The first four are fixed by the data-collection setup; the rest are tuning.

    `iterations`/`tolerance`: Newton converges in a handful of iterations on these scenes; MuJoCo's default
    of 100 iterations is a cap, and the tolerance decides the work. See `spd bench sim` for the measured
    effect of each setting.
    """

    timestep_s: float = SIM_DT_S
    integrator: mujoco.mjtIntegrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    cone: mujoco.mjtCone = mujoco.mjtCone.mjCONE_ELLIPTIC
    noslip_iterations: int = 1
    impratio: float = 10.0
    """Sharpa Wave's own setting: stiff tangential friction for grasping."""
    iterations: int = 100
    tolerance: float = 1e-8
    ls_iterations: int = 50
    noslip_tolerance: float = 1e-6
    sleep: bool = True
    """Let resting bodies sleep (MuJoCo's island sleeping): a tree whose velocity stays below
    `sleep_tolerance` stops being simulated until something touches it. A settled Jenga tower costs nothing
    until a hand reaches it; what an operator touches is always awake, so nothing they feel changes.
    Caveat: MuJoCo's sleep counters are not part of `mjSTATE_INTEGRATION`, so a state restored with
    `mj_setState` wakes everything and continues within ~0.1 mm of the original timeline, not bit-exactly;
    replays that start from the recorded initial state and apply the same operations are bit-exact."""
    sleep_tolerance: float = 2e-3
    """Measured on the Jenga tower: settling jitter falls below 2e-3 after ~0.4 s; 1e-3 never sleeps."""


DEFAULT_PHYSICS = PhysicsOptions()


def apply_physics_options(spec: mujoco.MjSpec, options: PhysicsOptions = DEFAULT_PHYSICS) -> None:
    """Write `options` into `spec.option` (in place)."""
    o = spec.option
    o.timestep = options.timestep_s
    o.integrator = options.integrator
    o.cone = options.cone
    o.noslip_iterations = options.noslip_iterations
    o.impratio = options.impratio
    o.iterations = options.iterations
    o.tolerance = options.tolerance
    o.ls_iterations = options.ls_iterations
    o.noslip_tolerance = options.noslip_tolerance
    if options.sleep:
        o.enableflags |= int(mujoco.mjtEnableBit.mjENBL_SLEEP)
        o.sleep_tolerance = options.sleep_tolerance
