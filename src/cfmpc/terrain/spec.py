"""The terrain spec grammar: one text per feature of the ground, parsed into a frozen feature.

Specs (numbers in the units their names carry; X0 is the distance (m) ahead of the start pose
along the +x axis of that pose, the robot's initial walking direction; default
:data:`DEFAULT_X0`)::

    slope:DEG[,X0]                          the ground rises at DEG degrees from X0 on
                                            (negative: falls)
    step:CM[,X0]                            the ground is CM centimetres higher from X0 on
                                            (negative: lower)
    stairs:RISE_CM,RUN_CM,COUNT[,X0]        COUNT risers of RISE_CM, the first at X0, one every
                                            RUN_CM (the treads), then the landing; negative
                                            rise: down, the robot starting on the top landing
    rough:AMP_CM[,WAVELENGTH_M[,SEED]]      a height field of amplitude AMP_CM (the largest
                                            |height| over the field is AMP_CM exactly), random
                                            heights every WAVELENGTH_M (default 0.5) drawn from
                                            SEED (default 0), level around the start

A malformed spec raises :class:`TerrainError`, one line naming the spec and the field, e.g.
``slope:abc: DEG: not a number``. Limits: |DEG| < 30, |CM| and |RISE_CM| <= 30,
RUN_CM >= 10 (the robot's own foot length is checked where the robot is known), 1 <= COUNT
<= 100, 0 <= AMP_CM <= 30, 0.1 <= WAVELENGTH_M <= 5, SEED >= 0, X0 in [0.2, 20] m. How
several specs compose: :func:`parse_specs`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any, ClassVar

from cfmpc.errors import CfmpcError

__all__ = [
    "DEFAULT_X0",
    "DEFAULT_WAVELENGTH",
    "KINDS",
    "USAGE",
    "TerrainError",
    "Slope",
    "Step",
    "Stairs",
    "Rough",
    "Feature",
    "parse_spec",
    "parse_specs",
    "profile_end",
]

#: Default distance (m) of a feature ahead of the start pose.
DEFAULT_X0 = 0.55
#: Default spacing (m) of the random heights of ``rough``.
DEFAULT_WAVELENGTH = 0.5
_X0_RANGE = (0.2, 20.0)  # m: ahead of the feet at the start, inside the scene
_MAX_SLOPE_DEG = 30.0
_MAX_HEIGHT_CM = 30.0
_MIN_RUN_CM = 10.0
_MAX_COUNT = 100
_WAVELENGTH_RANGE = (0.1, 5.0)  # m


class TerrainError(CfmpcError, ValueError):
    """A terrain spec (or a list of them) is malformed: one line naming the spec and field."""


def _check(ok: bool, feature: Any, field: str, message: str) -> None:
    if not ok:
        raise TerrainError(f"{feature.text}: {field}: {message}")


def _check_x0(f: Any) -> None:
    lo, hi = _X0_RANGE
    _check(lo <= f.x0 <= hi, f, "X0", f"must be in [{lo:g}, {hi:g}] m ahead of the start, "
           f"got {f.x0:g}")


@dataclasses.dataclass(frozen=True)
class Slope:
    """The ground rises at ``deg`` (deg; negative: falls) along +x of the start from ``x0``
    (m) on, until the next feature."""

    deg: float
    x0: float = DEFAULT_X0
    text: str = dataclasses.field(default="", compare=False)
    kind: ClassVar[str] = "slope"

    def check(self) -> None:
        """|deg| < 30, X0 in range."""
        m = _MAX_SLOPE_DEG
        _check(abs(self.deg) < m, self, "DEG", f"must be in (-{m:g}, {m:g}) deg, got {self.deg:g}")
        _check_x0(self)

    @property
    def grade(self) -> float:
        """Rise per metre (-)."""
        return math.tan(math.radians(self.deg))


@dataclasses.dataclass(frozen=True)
class Step:
    """The ground is ``cm`` (cm; negative: lower) higher from ``x0`` (m) on."""

    cm: float
    x0: float = DEFAULT_X0
    text: str = dataclasses.field(default="", compare=False)
    kind: ClassVar[str] = "step"

    def check(self) -> None:
        """|cm| <= 30, X0 in range."""
        m = _MAX_HEIGHT_CM
        _check(abs(self.cm) <= m, self, "CM", f"must be in [-{m:g}, {m:g}] cm, got {self.cm:g}")
        _check_x0(self)


@dataclasses.dataclass(frozen=True)
class Stairs:
    """``count`` risers of ``rise_cm`` (cm; negative: down), the first at ``x0`` (m), one every
    ``run_cm`` (cm), then a landing until the next feature."""

    rise_cm: float
    run_cm: float
    count: int
    x0: float = DEFAULT_X0
    text: str = dataclasses.field(default="", compare=False)
    kind: ClassVar[str] = "stairs"

    def check(self) -> None:
        """|rise| <= 30 cm, run >= 10 cm, 1 <= count <= 100, X0 in range."""
        m = _MAX_HEIGHT_CM
        _check(abs(self.rise_cm) <= m, self, "RISE_CM",
               f"must be in [-{m:g}, {m:g}] cm, got {self.rise_cm:g}")
        _check(self.run_cm >= _MIN_RUN_CM, self, "RUN_CM",
               f"must be >= {_MIN_RUN_CM:g} cm (a tread holds a foot), got {self.run_cm:g}")
        _check(1 <= self.count <= _MAX_COUNT, self, "COUNT",
               f"must be in [1, {_MAX_COUNT}], got {self.count}")
        _check_x0(self)

    @property
    def last_riser(self) -> float:
        """Distance (m) of the last riser ahead of the start."""
        return self.x0 + (self.count - 1) * self.run_cm / 100.0


@dataclasses.dataclass(frozen=True)
class Rough:
    """A height field: random heights every ``wavelength`` (m) from ``seed``, scaled so that
    the largest |height| is ``amp_cm`` (cm); level around the start (:mod:`cfmpc.terrain.rough`)."""

    amp_cm: float
    wavelength: float = DEFAULT_WAVELENGTH
    seed: int = 0
    text: str = dataclasses.field(default="", compare=False)
    kind: ClassVar[str] = "rough"

    def check(self) -> None:
        """0 <= amplitude <= 30 cm, wavelength in [0.1, 5] m, seed >= 0."""
        m = _MAX_HEIGHT_CM
        _check(0.0 <= self.amp_cm <= m, self, "AMP_CM",
               f"must be in [0, {m:g}] cm, got {self.amp_cm:g}")
        lo, hi = _WAVELENGTH_RANGE
        _check(lo <= self.wavelength <= hi, self, "WAVELENGTH_M",
               f"must be in [{lo:g}, {hi:g}] m, got {self.wavelength:g}")
        _check(self.seed >= 0, self, "SEED", f"must be >= 0, got {self.seed}")


Feature = Slope | Step | Stairs | Rough

_REQUIRED = object()


def _number(text: str) -> float:
    x = float(text)  # ValueError: "not a number"
    if not math.isfinite(x):
        raise OverflowError
    return x


def _integer(text: str) -> int:
    return int(text)


_Field = tuple[str, str, Callable[[str], Any], Any]  # label, attribute, convert, default
#: Per kind: its class and fields (label, attribute, converter, default).
_GRAMMAR: dict[str, tuple[type, tuple[_Field, ...]]] = {
    "slope": (Slope, (("DEG", "deg", _number, _REQUIRED), ("X0", "x0", _number, DEFAULT_X0))),
    "step": (Step, (("CM", "cm", _number, _REQUIRED), ("X0", "x0", _number, DEFAULT_X0))),
    "stairs": (Stairs, (("RISE_CM", "rise_cm", _number, _REQUIRED),
                        ("RUN_CM", "run_cm", _number, _REQUIRED),
                        ("COUNT", "count", _integer, _REQUIRED),
                        ("X0", "x0", _number, DEFAULT_X0))),
    "rough": (Rough, (("AMP_CM", "amp_cm", _number, _REQUIRED),
                      ("WAVELENGTH_M", "wavelength", _number, DEFAULT_WAVELENGTH),
                      ("SEED", "seed", _integer, 0))),
}
#: The known kinds, in the order of the grammar.
KINDS = tuple(_GRAMMAR)


def _usage(kind: str) -> str:
    fields = _GRAMMAR[kind][1]
    req = [f[0] for f in fields if f[3] is _REQUIRED]
    opt = [f[0] for f in fields if f[3] is not _REQUIRED]
    return f"{kind}:{','.join(req)}" + "".join(f"[,{o}" for o in opt) + "]" * len(opt)


#: One line per kind: its spec form.
USAGE = tuple(_usage(k) for k in KINDS)


def parse_spec(text: str) -> Feature:
    """One feature from its spec (module doc); :class:`TerrainError` names the spec and field."""
    if not isinstance(text, str):
        raise TerrainError(f"{text!r}: expected a spec text like slope:5 or step:2,0.6")
    spec = text.strip()
    kind, sep, rest = spec.partition(":")
    kind = kind.strip().lower()
    if kind not in _GRAMMAR:
        raise TerrainError(f"{spec or repr(text)}: unknown kind {kind!r}; known: "
                           + ", ".join(USAGE))
    cls, fields = _GRAMMAR[kind]
    parts = [p.strip() for p in rest.split(",")] if sep else []
    if len(parts) > len(fields):
        raise TerrainError(f"{spec}: {len(parts)} fields, expected {_usage(kind)}")
    values: dict[str, Any] = {"text": spec}
    for i, (label, attr, convert, default) in enumerate(fields):
        raw = parts[i] if i < len(parts) else ""
        if not raw:
            if default is _REQUIRED:
                raise TerrainError(f"{spec}: {label}: missing (expected {_usage(kind)})")
            values[attr] = default
            continue
        try:
            values[attr] = convert(raw)
        except OverflowError:
            raise TerrainError(f"{spec}: {label}: not a finite number") from None
        except ValueError:
            what = "not an integer" if convert is _integer else "not a number"
            raise TerrainError(f"{spec}: {label}: {what}") from None
    feature = cls(**values)
    feature.check()
    return feature


def profile_end(f: Feature) -> float:
    """Where a profile feature's own shape ends ahead of the start (m): its X0, the last riser
    of stairs (a later feature must start beyond it)."""
    return f.last_riser if isinstance(f, Stairs) else f.x0


def parse_specs(specs: Iterable[str] | str) -> tuple[Feature, ...]:
    """The features of a list of specs, ordered by X0 (rough: alone).

    Composition: slopes, steps and stairs line up along +x of the start, each from its X0 on
    the ground where the previous one leaves it (a slope lasts until the next feature, stairs
    end in a landing at their last riser); every X0 must lie beyond the previous feature's
    (beyond the last riser of stairs). A ``rough`` height field stands alone. A single text is
    one spec."""
    items: Sequence[str] = [specs] if isinstance(specs, str) else list(specs)
    features = [parse_spec(s) for s in items]
    rough = [f for f in features if isinstance(f, Rough)]
    if rough and len(features) > 1:
        other = next(f for f in features if f is not rough[0])
        raise TerrainError(f"{rough[0].text}: rough: cannot be combined with {other.text} "
                           "(a height field stands alone)")
    ordered = sorted(features, key=lambda f: getattr(f, "x0", 0.0))
    for a, b in itertools.pairwise(ordered):
        end = profile_end(a)
        if b.x0 <= end:
            where = "the last riser of " if isinstance(a, Stairs) else ""
            raise TerrainError(f"{b.text}: X0: {b.x0:g} m is not beyond {where}{a.text} "
                               f"(at {end:g} m)")
    return tuple(ordered)
