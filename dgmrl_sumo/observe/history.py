"""Fixed-length observation history (BEV frames t-2..t, graph snapshots t-6..t)."""

from __future__ import annotations

import numpy as np

_PADS = ("repeat_first", "zeros")


class History:
    """Ring of the last `length` items, stacked oldest first.

    An item is a numpy array, or a tuple of arrays (e.g. GraphBuilder.snapshot's
    (features, adjacency, mask)); then stacked() returns a tuple of stacks.
    reset(first_item) starts an episode: with pad="repeat_first" every slot holds a copy of the
    first item (nothing is carried across episodes), with pad="zeros" the older slots are zero.
    push(item) copies item into the ring (no reallocation while shapes and dtypes stay).
    stacked() returns new contiguous (length, *item.shape) arrays; stacked(out=...) fills given
    arrays instead.
    """

    def __init__(self, length: int, pad: str = "repeat_first"):
        if length < 1:
            raise ValueError("length must be >= 1")
        if pad not in _PADS:
            raise ValueError(f"pad must be one of {_PADS}, got {pad!r}")
        self.length = int(length)
        self.pad = pad
        self._bufs: list[np.ndarray] | None = None
        self._tuple = False
        self._head = 0  # index of the oldest item

    def _parts(self, item) -> list[np.ndarray]:
        if isinstance(item, (tuple, list)):
            return [np.asarray(x) for x in item]
        return [np.asarray(item)]

    def reset(self, first_item) -> None:
        """Start over with first_item as the newest item (older slots padded)."""
        parts = self._parts(first_item)
        self._tuple = isinstance(first_item, (tuple, list))
        bufs = self._bufs
        if (bufs is None or len(bufs) != len(parts)
                or any(b.shape[1:] != p.shape or b.dtype != p.dtype for b, p in zip(bufs, parts))):
            bufs = self._bufs = [np.empty((self.length,) + p.shape, dtype=p.dtype) for p in parts]
        for b, p in zip(bufs, parts):
            if self.pad == "repeat_first":
                b[...] = p
            else:
                b[:-1] = 0
                b[-1] = p
        self._head = 0

    def push(self, item) -> None:
        """Append item as the newest, dropping the oldest."""
        bufs = self._bufs
        if bufs is None:
            raise RuntimeError("History.push before reset")
        parts = self._parts(item)
        if len(parts) != len(bufs):
            raise ValueError(f"item has {len(parts)} parts, history holds {len(bufs)}")
        for b, p in zip(bufs, parts):
            if p.shape != b.shape[1:]:
                raise ValueError(f"item shape {p.shape} != history item shape {b.shape[1:]}")
            b[self._head] = p  # the oldest slot becomes the newest
        self._head = (self._head + 1) % self.length

    def stacked(self, out=None):
        """Items oldest first, (length, *item_shape), C-contiguous (a tuple for tuple items)."""
        bufs = self._bufs
        if bufs is None:
            raise RuntimeError("History.stacked before reset")
        if out is None:
            outs = [np.empty_like(b) for b in bufs]
        else:
            outs = list(out) if self._tuple else [out]
        h, k = self._head, self.length - self._head
        for o, b in zip(outs, bufs):
            if h == 0:
                o[...] = b
            else:
                o[:k] = b[h:]
                o[k:] = b[:h]
        return tuple(outs) if self._tuple else outs[0]

    def latest(self):
        """View(s) of the newest item (do not keep them across pushes)."""
        if self._bufs is None:
            raise RuntimeError("History.latest before reset")
        i = (self._head - 1) % self.length
        views = [b[i] for b in self._bufs]
        return tuple(views) if self._tuple else views[0]

    def __len__(self) -> int:
        return self.length


class RollingStack:
    """The last `length` items of a fixed shape, kept in a ring and written in place.

    `newest()` returns the slot of the newest item: write the first item of an episode into it,
    then call `pad_from_newest()` (every older slot becomes a copy of it). On each later step
    `advance()` drops the oldest item and returns the slot to write the new one into.
    `copy()` returns the items oldest first as a new (length, *shape) array (callers may keep it).
    """

    def __init__(self, length: int, shape: tuple[int, ...], dtype):
        if length < 1:
            raise ValueError("length must be >= 1")
        self.length = int(length)
        self._ring = np.zeros((self.length,) + tuple(shape), dtype=dtype)
        self._newest = self.length - 1

    def newest(self) -> np.ndarray:
        return self._ring[self._newest]

    def pad_from_newest(self) -> None:
        self._ring[:] = self._ring[self._newest]

    def advance(self) -> np.ndarray:
        self._newest = (self._newest + 1) % self.length
        return self._ring[self._newest]

    def copy(self) -> np.ndarray:
        start = (self._newest + 1) % self.length  # the oldest item
        if start == 0:
            return self._ring.copy()
        return np.concatenate((self._ring[start:], self._ring[:start]))
