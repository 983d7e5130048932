"""Small pieces shared by the agents: devices, observation tensors, atomic saves, polyak."""

from __future__ import annotations

import os
import pickle
import zipfile
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from dgmrl_sumo.buffers.replay import space_spec
from dgmrl_sumo.core.errors import UserInputError
from dgmrl_sumo.core.files import atomic_file
from dgmrl_sumo.core.paths import display

DEFAULT_N_NODES, DEFAULT_NODE_FEATURES = 10, 8


def spec_to_plain(spec: Mapping[str, tuple[tuple[int, ...], np.dtype]]) -> dict[str, list]:
    """``{key: [shape list, dtype str]}``: safe for torch.load(weights_only=True) and yaml."""
    return {k: [list(shape), np.dtype(dt).str] for k, (shape, dt) in spec.items()}


def plain_to_spec(plain: Mapping[str, Any]) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Inverse of :func:`spec_to_plain`."""
    return {k: (tuple(int(d) for d in v[0]), np.dtype(v[1])) for k, v in plain.items()}


def graph_dims(spec: Mapping[str, tuple[tuple[int, ...], np.dtype]]) -> tuple[int, int]:
    """(node_feature_dim, n_nodes) from node_features (T, N, F); defaults if absent."""
    if "node_features" in spec:
        shape = spec["node_features"][0]
        return int(shape[-1]), int(shape[-2])
    return DEFAULT_NODE_FEATURES, DEFAULT_N_NODES


def obs_spec(obs_space: Any) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Observation spec from a gymnasium Dict space, a ``{key: (shape, dtype)}`` mapping or the
    plain form stored in checkpoints."""
    spaces = getattr(obs_space, "spaces", obs_space)
    first = next(iter(spaces.values()), None)
    if isinstance(first, list):
        return plain_to_spec(spaces)
    return space_spec(obs_space)


def obs_to_tensors(obs: Mapping[str, Any], keys: Iterable[str],
                   spec: Mapping[str, tuple[tuple[int, ...], np.dtype]],
                   device: torch.device) -> tuple[dict[str, torch.Tensor], bool]:
    """Batched tensors on ``device`` for ``keys``; also whether the input had no batch axis."""
    out, unbatched = {}, False
    for k in keys:
        v = obs[k]
        t = v if isinstance(v, torch.Tensor) else torch.from_numpy(np.asarray(v, spec[k][1]))
        if t.dim() == len(spec[k][0]):
            t, unbatched = t.unsqueeze(0), True
        out[k] = t.to(device, non_blocking=True)
    return out, unbatched


def atomic_torch_save(obj: Any, path: str | os.PathLike) -> None:
    """torch.save, written atomically (never half-written)."""
    with atomic_file(path) as f:
        torch.save(obj, f)


def _numpy_safe_globals() -> list:
    """What numpy arrays, scalars and dtypes need to load under weights_only (no code runs). `bytes`
    too: an empty array (a replay with nothing in it yet) pickles its data as a call of bytes()."""
    core = getattr(np, "_core", None) or np.core  # numpy 2 / numpy 1
    names = [core.multiarray._reconstruct, core.multiarray.scalar, np.ndarray, np.dtype, bytes]
    return names + sorted({type(np.dtype(c)) for c in "?bBhHiIlLqQefdgFDGUSO"}, key=str)


def load_checkpoint(path: str | os.PathLike, device: torch.device | str = "cpu") -> dict:
    """torch.load with weights_only (numpy arrays, scalars and RNG states allowed); a missing or
    unreadable file is a UserInputError."""
    path = Path(path)
    if not path.is_file():
        raise UserInputError(f"{display(path)}: no such file")
    try:
        with torch.serialization.safe_globals(_numpy_safe_globals()):
            return torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # noqa: BLE001 - any unpickling failure means a bad file
        raise UserInputError(f"{display(path)}: cannot be read as a checkpoint ({_why_unreadable(path, e)})") from e


def _why_unreadable(path: Path, error: Exception) -> str:
    """A short reason for torch.load's failure (its own message is a page of advice)."""

    if not zipfile.is_zipfile(path):
        return "damaged or truncated, or not a torch file"
    if isinstance(error, pickle.UnpicklingError):
        return "it holds Python objects other than tensors and plain data, which are not loaded"
    return f"damaged torch file: {str(error).split('.')[0]}"


@torch.no_grad()
def polyak_update(source: nn.Module, target: nn.Module, tau: float) -> None:
    """target <- (1 - tau) target + tau source, parameters and float buffers."""
    src = list(source.parameters()) + [b for b in source.buffers() if b.is_floating_point()]
    tgt = list(target.parameters()) + [b for b in target.buffers() if b.is_floating_point()]
    torch._foreach_lerp_(tgt, src, tau)


def set_requires_grad(modules: Iterable[nn.Module], flag: bool) -> None:
    """Switch requires_grad for all parameters of ``modules``."""
    for m in modules:
        for p in m.parameters():
            p.requires_grad_(flag)


def make_adam(params: Iterable[torch.nn.Parameter], lr: float) -> torch.optim.Adam:
    """Adam with the fused kernel (one kernel per step, CPU and CUDA): the default per-tensor
    loop costs ~60x more on a busy 2-core CPU (measured 240 ms vs 3.4 ms per critic step)."""
    params = list(params)
    try:
        return torch.optim.Adam(params, lr=lr, fused=True)
    except (RuntimeError, TypeError, ValueError):  # e.g. a device without a fused kernel
        return torch.optim.Adam(params, lr=lr, foreach=True)


def only_modules(nets_state: Mapping[str, Any], modules: Iterable[str]) -> dict[str, Any]:
    """The entries of a ModuleDict's state_dict that belong to `modules` (its top-level names)."""
    keep = set(modules)
    return {k: v for k, v in nets_state.items() if k.split(".", 1)[0] in keep}


def load_modules(nets: nn.ModuleDict, nets_state: Mapping[str, Any], modules: Iterable[str]) -> None:
    """Load a state of `modules` only (an acting-only export) into `nets`; the other modules keep
    their initial weights. A state that lacks one of `modules` or holds a module `nets` has not is an error."""
    missing, unexpected = nets.load_state_dict(dict(nets_state), strict=False)
    keep = set(modules)
    lacking = [k for k in missing if k.split(".", 1)[0] in keep]
    if lacking or unexpected:
        raise UserInputError(f"checkpoint: the acting networks do not match (missing {lacking[:3]}, "
                             f"unexpected {list(unexpected)[:3]})")
