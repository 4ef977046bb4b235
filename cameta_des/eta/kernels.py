"""The C kernels' boundary: every buffer checked against what the kernel reads, then its address.

heat.c, gru.c and network.c take raw addresses and trust them: a buffer of another dtype is
read as garbage, a strided one out of order, a short one out of bounds. So each call site
hands every buffer through :func:`address`, with the dtype and shape the C code reads given
the call's scalars, and the bounds of the index arrays that address other buffers (a min and
a max: cheap). A violation is a ``ValueError`` naming the kernel and the argument, never a
read or a write out of bounds.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
import numpy.typing as npt
import torch

Dtype = Literal["float32", "float64", "int64", "bool"]  # what the kernels read
_TORCH = {"float32": torch.float32, "float64": torch.float64, "int64": torch.int64,
          "bool": torch.bool}
_NUMPY = {name: np.dtype(name) for name in _TORCH}  # (native byte order)


def refuse(kernel: str, name: str, expected: str, found: str) -> ValueError:
    """The error for argument ``name`` of ``kernel``: what it must be, and what it is."""
    return ValueError(f"{kernel}: {name}: expected {expected}, found {found}")


def address(kernel: str, name: str, x: torch.Tensor | npt.NDArray[Any], dtype: Dtype,
            shape: tuple[int | None, ...], within: tuple[int, int] | None = None,
            order: Literal["rising", "falling"] | None = None) -> int:
    """The address of ``x``, argument ``name`` of ``kernel``, once it is a C-contiguous
    buffer (a tensor: on the CPU) of ``dtype`` and ``shape`` (None: any size, where the C
    code needs that dimension only to agree with another argument, checked there).
    ``within``: the bounds [lo, hi) of its values, where they index another buffer;
    ``order``: its values never fall, or never rise (offsets: a fall is a negative count,
    and C writes before the start)."""
    if isinstance(x, torch.Tensor):
        if x.dtype != _TORCH[dtype]:
            raise refuse(kernel, name, f"dtype {dtype}", str(x.dtype).removeprefix("torch."))
        if not x.is_cpu:
            raise refuse(kernel, name, "a tensor on the CPU", f"one on {x.device}")
        _shape(kernel, name, tuple(x.shape), shape)
        if not x.is_contiguous():
            raise refuse(kernel, name, "a C-contiguous buffer", f"strides {x.stride()}")
        at = x.data_ptr()
        if within is not None or order is not None:
            _values(kernel, name, x, within, order)
        return at
    if x.dtype != _NUMPY[dtype]:
        raise refuse(kernel, name, f"dtype {dtype}", str(x.dtype))
    _shape(kernel, name, x.shape, shape)
    if not x.flags.c_contiguous:
        steps = tuple(s // x.itemsize for s in x.strides)
        raise refuse(kernel, name, "a C-contiguous buffer", f"strides {steps}")
    if within is not None or order is not None:
        _values(kernel, name, x, within, order)
    return int(x.ctypes.data)


def _dims(shape: tuple[int | None, ...]) -> str:
    inner = ", ".join("any" if d is None else str(d) for d in shape)
    return f"({inner},)" if len(shape) == 1 else f"({inner})"


def _shape(kernel: str, name: str, found: tuple[int, ...],
           shape: tuple[int | None, ...]) -> None:
    if found == shape:
        return
    if len(found) != len(shape) or any(d is not None and d != f
                                       for d, f in zip(shape, found, strict=False)):
        raise refuse(kernel, name, f"shape {_dims(shape)}", _dims(found))


def _values(kernel: str, name: str, x: torch.Tensor | npt.NDArray[Any],
            within: tuple[int, int] | None, order: Literal["rising", "falling"] | None
            ) -> None:
    """:func:`address`'s checks of the values of ``x`` (a 1-D index array; a tensor's
    bounds by PyTorch's one pass, its order as an array: numpy's few operations on small
    arrays cost less)."""
    v = x.numpy() if isinstance(x, torch.Tensor) else x
    if v.size == 0:
        return
    if within is not None:
        if isinstance(x, torch.Tensor):
            low, high = (int(b) for b in torch.aminmax(x))
        else:
            low, high = int(v.min()), int(v.max())
        if low < within[0] or high >= within[1]:
            raise refuse(kernel, name, f"values in [{within[0]}, {within[1]})",
                         f"values from {low} to {high}")
    if order is not None and len(v) > 1:
        turn = v[1:] < v[:-1] if order == "rising" else v[1:] > v[:-1]
        if turn.any():
            at = int(np.flatnonzero(turn)[0]) + 1
            never = "fall" if order == "rising" else "rise"
            raise refuse(kernel, name, f"values that never {never}",
                         f"{int(v[at - 1])} then {int(v[at])} at {at}")
