"""safetensors files of the run store: written atomically, read back with clear errors.

safetensors holds raw tensor bytes and a JSON header, so loading a file can never run code the way
a pickle (``torch.load``) can; nothing here falls back to pickle.
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch
from safetensors import SafetensorError, safe_open
from safetensors.torch import save_file

from cac_explain.runs.atomic import replace_file
from cac_explain.runs.errors import CorruptCheckpointError


def _storable(tensors: Mapping[str, torch.Tensor], dtype: torch.dtype | None) -> dict[str, Any]:
    """CPU, contiguous tensors with no two sharing memory (safetensors refuses aliases)."""
    storable: dict[str, torch.Tensor] = {}
    seen_storages: set[int] = set()
    for name, tensor in tensors.items():
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"tensor {name!r} is a {type(tensor).__name__}, not a torch.Tensor")
        tensor = tensor.detach().to("cpu")
        if dtype is not None and tensor.is_floating_point():
            tensor = tensor.to(dtype)
        tensor = tensor.contiguous()
        storage = tensor.untyped_storage().data_ptr()
        if storage in seen_storages and tensor.numel() > 0:
            tensor = tensor.clone()
        seen_storages.add(tensor.untyped_storage().data_ptr())
        storable[name] = tensor
    return storable


def encode_metadata(metadata: Mapping[str, Any]) -> dict[str, str]:
    """safetensors headers hold str -> str; each value is stored as its JSON text."""
    return {str(key): json.dumps(value) for key, value in metadata.items()}


def decode_metadata(header: Mapping[str, str] | None) -> dict[str, Any]:
    decoded: dict[str, Any] = {}
    for key, text in (header or {}).items():
        try:
            decoded[key] = json.loads(text)
        except ValueError:
            # A file written by another tool: its plain string is the value.
            decoded[key] = text
    return decoded


def save_tensors(
    path: Path,
    tensors: Mapping[str, torch.Tensor],
    metadata: Mapping[str, Any],
    dtype: torch.dtype | None = None,
) -> None:
    """Write ``tensors`` to ``path`` atomically (temp file, fsync, rename)."""
    storable = _storable(tensors, dtype)
    header = encode_metadata(metadata)
    replace_file(path, lambda temp: save_file(storable, str(temp), metadata=header))


def load_tensors(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read a safetensors file; anything but a complete, valid one is a CorruptCheckpointError."""
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise CorruptCheckpointError(path, "file does not exist") from None
    if size == 0:
        raise CorruptCheckpointError(path, "empty file (0 bytes)")
    try:
        with safe_open(str(path), framework="pt") as handle:
            metadata = decode_metadata(handle.metadata())
            tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    except (SafetensorError, OSError, ValueError) as error:
        raise CorruptCheckpointError(
            path, f"not a complete safetensors file ({size} bytes): {error}"
        ) from error
    return tensors, metadata
