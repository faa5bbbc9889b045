"""Named layouts of flat vectors: ordered blocks with sizes, used instead of hand-written slices.

Every vector of a stage (state x, input u, parameters p, cost residual y, constraint h) is
described by a :class:`Layout`. Symbolic code splits a CasADi vector into named blocks
(``layout.split(x)["v"]``), numeric code packs and unpacks NumPy arrays by name with size
checks, so that a changed block size is caught where the layout is used instead of silently
shifting every index after it.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

import casadi as ca
import numpy as np

from cfmpc.errors import ProblemError

__all__ = ["Layout"]


def _numel(vec: Any) -> int:
    if isinstance(vec, (ca.SX, ca.MX, ca.DM)):
        if vec.shape[1] != 1 and vec.shape[0] != 1 and vec.numel() > 0:
            raise ProblemError(f"expected a vector, got a {vec.shape[0]}x{vec.shape[1]} matrix")
        return int(vec.numel())
    return int(np.asarray(vec).size)


class Layout:
    """Ordered named blocks of a flat vector.

    ``Layout([("q", 18), ("v", 18)], name="x_wb")``; a mapping ``{"q": 18, "v": 18}`` works too
    (insertion order). Block names are unique identifiers; sizes are integers >= 0.
    Two layouts are equal when their block names and sizes are equal (the name is a label).
    """

    __slots__ = ("_name", "_names", "_sizes", "_offsets", "_index")

    def __init__(
        self, blocks: Iterable[tuple[str, int]] | Mapping[str, int] = (), *, name: str = "layout"
    ) -> None:
        items = list(blocks.items()) if isinstance(blocks, Mapping) else list(blocks)
        self._name = str(name)
        names: list[str] = []
        sizes: list[int] = []
        for item in items:
            try:
                block, size = item
            except (TypeError, ValueError):
                raise ProblemError(
                    f"layout '{name}': blocks are (name, size) pairs, got {item!r}"
                ) from None
            if not isinstance(block, str) or not block.isidentifier():
                raise ProblemError(f"layout '{name}': block name {block!r} is not an identifier")
            if block in names:
                raise ProblemError(f"layout '{name}': block '{block}' appears twice")
            if isinstance(size, bool) or not isinstance(size, (int, np.integer)) or size < 0:
                raise ProblemError(
                    f"layout '{name}': block '{block}' needs an integer size >= 0, got {size!r}"
                )
            names.append(block)
            sizes.append(int(size))
        self._names = tuple(names)
        self._sizes = tuple(sizes)
        self._offsets = tuple(int(v) for v in np.concatenate([[0], np.cumsum(sizes, dtype=int)]))
        self._index = {n: i for i, n in enumerate(names)}

    # ------------------------------------------------------------------ structure
    @property
    def name(self) -> str:
        """Label used in error messages."""
        return self._name

    @property
    def names(self) -> tuple[str, ...]:
        """Block names in order."""
        return self._names

    @property
    def sizes(self) -> tuple[int, ...]:
        """Block sizes in order."""
        return self._sizes

    @property
    def size(self) -> int:
        """Total number of elements."""
        return self._offsets[-1]

    def __iter__(self) -> Iterator[str]:
        return iter(self._names)

    def __contains__(self, block: object) -> bool:
        return block in self._index

    def __len__(self) -> int:
        """Number of blocks (use :attr:`size` for the number of elements)."""
        return len(self._names)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Layout):
            return NotImplemented
        return self._names == other._names and self._sizes == other._sizes

    def __hash__(self) -> int:
        return hash((self._names, self._sizes))

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}={s}" for n, s in zip(self._names, self._sizes, strict=True))
        return f"Layout({self._name}: {inner}; size={self.size})"

    def items(self) -> Iterator[tuple[str, int]]:
        """(name, size) pairs in order."""
        return iter(zip(self._names, self._sizes, strict=True))

    def _pos(self, block: str) -> int:
        try:
            return self._index[block]
        except KeyError:
            raise ProblemError(
                f"layout '{self._name}' has no block '{block}' (blocks: {list(self._names)})"
            ) from None

    def block_size(self, block: str) -> int:
        """Size of one block."""
        return self._sizes[self._pos(block)]

    def slice(self, block: str) -> slice:
        """The elements of ``block`` as a slice."""
        i = self._pos(block)
        return slice(self._offsets[i], self._offsets[i + 1])

    def index(self, block: str, element: int = 0) -> int:
        """Flat index of element ``element`` (0-based) of ``block``."""
        i = self._pos(block)
        if not 0 <= element < self._sizes[i]:
            raise ProblemError(
                f"layout '{self._name}': element {element} out of range for block '{block}' "
                f"of size {self._sizes[i]}"
            )
        return self._offsets[i] + int(element)

    def indices(self, *blocks: str) -> np.ndarray:
        """Flat indices (int array, in the given block order) of one or more blocks."""
        parts = [np.arange(self.slice(b).start, self.slice(b).stop) for b in blocks]
        return np.concatenate(parts).astype(int) if parts else np.zeros(0, dtype=int)

    def offsets(self) -> dict[str, int]:
        """Start offset of every block."""
        return {n: self._offsets[i] for i, n in enumerate(self._names)}

    # ------------------------------------------------------------------ combination
    def concat(self, other: Layout, *, name: str | None = None) -> Layout:
        """This layout followed by ``other`` (block names must stay unique)."""
        return Layout(list(self.items()) + list(other.items()), name=name or self._name)

    # ------------------------------------------------------------------ symbolic / numeric
    def sym(self, prefix: str | None = None, kind: type = ca.SX) -> Any:
        """A symbolic column vector of this size (``kind`` = casadi.SX or casadi.MX)."""
        return kind.sym(prefix or self._name, self.size)

    def check(self, vec: Any, what: str = "") -> None:
        """Raise ProblemError unless ``vec`` (CasADi or array) has exactly :attr:`size` elements."""
        n = _numel(vec)
        if n != self.size:
            label = f" ({what})" if what else ""
            raise ProblemError(
                f"layout '{self._name}'{label}: expected {self.size} elements, got {n}"
            )

    def split(self, vec: Any) -> dict[str, Any]:
        """Blocks of a CasADi or NumPy vector by name (NumPy views or CasADi sub-expressions)."""
        self.check(vec)
        if isinstance(vec, (ca.SX, ca.MX, ca.DM)):
            col = vec if vec.shape[1] == 1 else vec.T
            return {n: col[self.slice(n)] for n in self._names}
        arr = np.asarray(vec).reshape(-1)
        return {n: arr[self.slice(n)] for n in self._names}

    def unpack(self, vec: Any) -> dict[str, np.ndarray]:
        """Copies of the blocks of a numeric vector by name."""
        arr = np.asarray(vec, dtype=float).reshape(-1)
        self.check(arr)
        return {n: arr[self.slice(n)].copy() for n in self._names}

    def pack(
        self, values: Mapping[str, Any] | None = None, *, fill: float = 0.0, **blocks: Any
    ) -> np.ndarray:
        """A float vector from blocks given by name (mapping and/or keywords).

        Scalars broadcast to the block size; missing blocks get ``fill``; unknown names and
        wrong sizes raise ProblemError.
        """
        given: dict[str, Any] = dict(values or {})
        given.update(blocks)
        out = np.full(self.size, float(fill))
        for block, val in given.items():
            sl = self.slice(block)
            arr = np.asarray(val, dtype=float).reshape(-1)
            if arr.size == 1:
                out[sl] = arr[0]
            elif arr.size == sl.stop - sl.start:
                out[sl] = arr
            else:
                raise ProblemError(
                    f"layout '{self._name}': block '{block}' has {sl.stop - sl.start} elements, "
                    f"got {arr.size}"
                )
        return out
