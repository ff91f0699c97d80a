"""MuJoCo's step called from compiled code: the two halves of ``mj_step`` (``mj_step2``,
``mj_step1``) by their addresses in the MuJoCo library the bindings loaded, on a model's and a
data's own addresses (``MjModel._address``, ``MjData._address``).

The addresses are arguments, not constants of the compiled code, so a kernel that calls them is
cached like any other (``services.warm``). The call is the bindings' own: the same library, the
same structures, so a step called here is bit for bit the step ``mujoco.mj_step1`` makes
(``tests/test_bit_identity.py``). A kernel that calls them must hold the GIL (no ``nogil``):
MuJoCo's handlers of its warnings and errors, installed by the bindings, run Python.
"""

from __future__ import annotations

import ctypes
import functools
from pathlib import Path

import mujoco
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

__all__ = ["call_model_data", "step_addresses"]


@intrinsic
def call_model_data(typingctx, fn, model, data):  # pragma: no cover - compiled
    """Call ``void fn(const mjModel*, mjData*)`` at the address ``fn`` on ``model`` and
    ``data`` (addresses, int64)."""
    sig = types.void(types.int64, types.int64, types.int64)

    def codegen(context, builder, signature, args):
        ptr = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [ptr, ptr])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(f, [builder.inttoptr(args[1], ptr), builder.inttoptr(args[2], ptr)])
        return context.get_dummy_value()

    return sig, codegen


@functools.cache
def _library() -> ctypes.CDLL:
    """The MuJoCo library the bindings loaded (opening it again gives the same one)."""
    folder = Path(mujoco.__file__).parent
    path = folder / f"libmujoco.so.{mujoco.__version__}"
    if not path.is_file():
        found = sorted(folder.glob("libmujoco.so*"))
        if not found:
            raise RuntimeError(f"no libmujoco.so beside the mujoco bindings in {folder}")
        path = found[0]
    return ctypes.CDLL(str(path))


def step_addresses(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """``mj_step1``'s and ``mj_step2``'s addresses, then ``model``'s and ``data``'s, for a
    kernel that steps ``data`` (int64)."""
    lib = _library()
    return np.array([ctypes.cast(lib.mj_step1, ctypes.c_void_p).value,
                     ctypes.cast(lib.mj_step2, ctypes.c_void_p).value,
                     model._address, data._address], dtype=np.int64)
