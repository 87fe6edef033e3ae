"""Native MuJoCo behind a brax MJX task, for comparison (docs/benchmarks.md, "Physics options").

``use_native_physics(brax_env)`` swaps a brax MJX env's ``pipeline_step`` (its ``n_frames`` physics
steps per env step) for native MuJoCo's ``mj_step`` called from inside the jitted program through
``jax.pure_callback``; everything else (reset and its forward kinematics, observation, reward,
termination, the lead car) is the task's own JAX code, unchanged. The MuJoCo state the next step
depends on (qpos, qvel, act, qacc_warmstart, time) stays in the jitted state, so a rollout is a
pure function of its inputs; the callback also returns what brax's Hopper and HalfCheetah read
(xpos, xquat, cvel, subtree_com: brax's ``x``/``xd``). Other MJX data fields (contacts, forces)
keep their values from the reset, so tasks reading them (Ant-cross) would be wrong with it.

Measured, it does not pay: on a 2-core CPU MJX's env step costs 0.32 ms and this one 0.65 ms
(the callback's own overhead), and SAC's 1-env loop ran 0.99x as fast with it, so no command
offers it (``python bench/throughput.py --physics``). Native MuJoCo is a different simulator
(the XML's solver caps, other rounding): agreement with MJX in ``tests/test_native_physics.py``.
"""
from __future__ import annotations

import threading

import jax
import jax.numpy as jnp
import numpy as np

# what the callback carries in (the MuJoCo state the step depends on) and out (plus brax's x/xd inputs)
STATE = ("qpos", "qvel", "act", "qacc_warmstart", "time")
KINEMATICS = ("xpos", "xquat", "cvel", "subtree_com")


class NativeStepper:
    """``n_frames`` native ``mj_step`` s of ``mj_model``: a host function on packed float32 vectors.

    In: the non-empty ``STATE`` fields and the controls, concatenated (``pack_in``); out: the
    non-empty ``STATE`` and the ``KINEMATICS`` fields, concatenated. One array each way, because
    a ``pure_callback``'s cost on XLA:CPU grows with its number of arrays (measured here under
    load: 0.14 ms a call with one array, 0.49 ms with nine).
    """

    def __init__(self, mj_model, n_frames: int):
        import mujoco
        self.mujoco, self.model, self.n_frames = mujoco, mj_model, int(n_frames)
        d = mujoco.MjData(mj_model)
        self.fields_in = tuple(k for k in STATE if np.size(getattr(d, k)) > 0 or k == "time")
        self.fields_out = self.fields_in + KINEMATICS
        self.shapes = {k: np.shape(getattr(d, k)) for k in STATE + KINEMATICS}
        self.size_in = sum(int(np.prod(self.shapes[k])) for k in self.fields_in) + mj_model.nu
        self.size_out = sum(int(np.prod(self.shapes[k])) for k in self.fields_out)
        # One MjData behind a lock, not one per thread: XLA runs callbacks on its worker threads,
        # whose Python thread state (and a threading.local's MjData with it) is torn down after each
        # call: that segfaulted here. Every field a step reads is set before it, so sharing is exact.
        self._data, self._lock = d, threading.Lock()

    def split(self, flat, fields):
        """The named fields of packed vectors ``flat`` (..., size), as arrays (..., *shape)."""
        out, i = {}, 0
        for k in fields:
            n = int(np.prod(self.shapes[k]))
            out[k] = flat[..., i:i + n].reshape(flat.shape[:-1] + self.shapes[k])
            i += n
        return out

    def __call__(self, packed):
        packed = np.asarray(packed, np.float64)
        batch = packed.shape[:-1]
        rows = packed.reshape(-1, self.size_in)
        out = np.empty((rows.shape[0], self.size_out), np.float32)
        d, mj = self._data, self.mujoco
        with self._lock:
            for i, row in enumerate(rows):
                mj.mj_resetData(self.model, d)
                f = self.split(row[:-self.model.nu], self.fields_in)
                for k in self.fields_in:
                    if k == "time":
                        d.time = float(f[k])
                    else:
                        getattr(d, k)[:] = f[k]
                d.ctrl[:] = row[-self.model.nu:]
                for _ in range(self.n_frames):
                    mj.mj_step(self.model, d)
                out[i] = np.concatenate([np.ravel(getattr(d, k)) for k in self.fields_out])
        return out.reshape(batch + (self.size_out,))


def use_native_physics(brax_env):
    """Make ``brax_env`` (a brax ``PipelineEnv`` on the MJX backend) step with native MuJoCo (in place)."""
    from brax.base import Motion, Transform

    sys = brax_env.sys
    stepper = NativeStepper(sys.mj_model, brax_env._n_frames)
    root = np.asarray(sys.body_rootid[1:])

    def pipeline_step(state, action):
        packed = jnp.concatenate([jnp.ravel(getattr(state, k)).astype(jnp.float32) for k in stepper.fields_in]
                                 + [jnp.asarray(action, jnp.float32)])
        flat = jax.pure_callback(stepper, jax.ShapeDtypeStruct((stepper.size_out,), jnp.float32), packed,
                                 vmap_method="broadcast_all")
        out = stepper.split(flat, stepper.fields_out)
        x = Transform(pos=out["xpos"][1:], rot=out["xquat"][1:])
        cvel = Motion(vel=out["cvel"][1:, 3:], ang=out["cvel"][1:, :3])
        xd = Transform.create(pos=out["xpos"][1:, :] - out["subtree_com"][root]).vmap().do(cvel)
        return state.replace(ctrl=action, q=out["qpos"], qd=out["qvel"], x=x, xd=xd, **out)

    brax_env.pipeline_step = pipeline_step
    brax_env.physics = "native"
    return brax_env
