"""Map layers as plugins: the layer protocol, the per-scan context and the registry.

A layer is one object that :class:`offroad.mapping.mapper.Mapper` updates from every
scan. It declares what it reads; the Mapper orders the updates by those declarations and
never names a layer. Registering the class with its pydantic section
(:func:`register_layer`) is all it takes for ``MapperConfig`` to accept that section and
for ``Mapper.from_config`` to build the layer.

The protocol (:class:`MapLayer`):

* ``integrate(ctx)``: update from one :class:`ScanContext`; returns the flat indices (C
  order on the Mapper's 2D grid) of the cells whose outputs changed, for the layers that
  read this one, or None;
* ``outputs()``: the layer's arrays by name (views, not copies; :class:`LayerOutputs`
  makes each view only when it is looked up);
* ``reset()`` and ``nbytes``;
* ``from_config(section, cfg, grid2d)`` (classmethod, for registered layers): the layer
  built from its own section of ``cfg`` (None without a section), or None when disabled.

Declarations, class or instance attributes (defaults in brackets):

* ``inputs`` [()]: layers read, required; ``optional_inputs`` [()]: read when present;
* ``needs_ground`` [False]: reads the ground classes (:attr:`ScanContext.classes`,
  :attr:`ScanContext.heights`);
* ``needs_returns`` [False]: reads the split of the returns (:attr:`ScanContext.returns`;
  implies ``needs_ground``);
* ``needs_labels`` [False]: not called for scans without labels;
* ``concurrent`` [False]: may update on the Mapper's second thread while the others
  update: reads only the scan and the pose, and no layer reads it;
* ``deferred`` [False]: computed when read (below).

A deferred layer's ``integrate`` only notes what its inputs changed (pending cells);
``flush(ctx, window=None, box=None)`` computes the pending cells (all, or those that reach
the cell window ``(i0, i1, j0, j1)``, narrowed by a layer-specific ``box``) and returns
the cells whose outputs changed, which the Mapper passes to the ``integrate`` of the
layers that read it. ``pending`` counts the cells not yet computed. A layer that reads a
deferred layer must be deferred too; one whose inputs are all deferred is not called per
scan, only with its inputs' flushed changes.
"""

from __future__ import annotations

import heapq
import importlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np

if TYPE_CHECKING:
    from pydantic import BaseModel

    from offroad.mapping.config import MapperConfig
    from offroad.mapping.grid import GridSpec
    from offroad.mapping.mapper import MapperStats
    from offroad.mapping.scan import Scan

#: Modules whose classes register the built-in layers, in the order the layers are built
#: (and, where their inputs leave it open, updated).
BUILTIN_MODULES = (
    "offroad.mapping.occupancy",
    "offroad.mapping.elevation",
    "offroad.mapping.dropoff",
    "offroad.mapping.semantic",
    "offroad.mapping.traversability",
    "offroad.mapping.costmap",
)


class ScanReturns(NamedTuple):
    """The returns of one scan that measure something at their end point (hits inside
    the range limits), split by use.

    Attributes:
        elevation_points: ``[E, 3]`` supporting-surface returns, metres, world frame.
        semantic_points: ``[S, 3]`` labelled returns that are not overhead, metres, world.
        semantic_labels: ``[S]`` int64 labels of ``semantic_points``.
        elevation_origins: Where the beams of ``elevation_points`` start, metres, world,
            as the kernels take it (:mod:`offroad.mapping.origins`): ``[E, 3]`` for a
            sweep taken while moving, else the scan's ``(x, y, z)``.
    """

    elevation_points: np.ndarray
    semantic_points: np.ndarray
    semantic_labels: np.ndarray
    elevation_origins: np.ndarray | tuple[float, float, float]


class LayerOutputs(Mapping):
    """A layer's outputs by name, each read from a layer attribute when looked up.

    Args:
        layer: The layer.
        attributes: Output name -> name of the layer attribute that gives it (an array,
            usually a read-only view).
    """

    __slots__ = ("_layer", "_attributes")

    def __init__(self, layer: object, attributes: Mapping[str, str]):
        self._layer = layer
        self._attributes = attributes

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            attribute = self._attributes[name]
        except KeyError:
            raise KeyError(
                f"{type(self._layer).__name__} has no output {name!r} "
                f"(outputs: {list(self._attributes)})"
            ) from None
        return getattr(self._layer, attribute)

    def __iter__(self) -> Iterator[str]:
        return iter(self._attributes)

    def __len__(self) -> int:
        return len(self._attributes)


class ScanContext:
    """What one update gives the layers: built by the Mapper once per scan, and once per
    flush of a deferred layer (then without scan).

    Attributes:
        scan: The validated scan (finite rows, dropped labels removed); None in a flush.
        pose: ``[6]`` robot base pose ``(x, y, z, roll, pitch, yaw)``, world frame,
            metres/radians; None in a flush.
        stats: The :class:`offroad.mapping.mapper.MapperStats` being filled; None in a
            flush.
        classes: ``[M]`` int8 ground class per scan row (``offroad.mapping.ground``), None
            unless a layer needs the ground.
        heights: ``[M]`` height of each row above the local ground, metres, or None.
        returns: The :class:`ScanReturns` split, or None unless a layer needs the returns
            (made before the first layer that does).
    """

    __slots__ = (
        "scan",
        "pose",
        "stats",
        "classes",
        "heights",
        "returns",
        "_layers",
        "_changed",
        "_reader",
    )

    def __init__(
        self,
        scan: Scan | None,
        pose: np.ndarray | None,
        stats: MapperStats | None,
        layers: Mapping[str, MapLayer],
    ):
        self.scan = scan
        self.pose = pose
        self.stats = stats
        self.classes = None
        self.heights = None
        self.returns: ScanReturns | None = None
        self._layers = layers
        self._changed: dict[str, np.ndarray | None] = {}
        self._reader: LayerNode | None = None

    def outputs(self, name: str) -> Mapping[str, np.ndarray] | None:
        """The outputs of input layer ``name`` (None for an optional input that is absent).

        Raises:
            KeyError: if the calling layer did not declare ``name`` among its inputs.
        """
        layer = self._input(name)
        return None if layer is None else layer.outputs()

    def changed(self, name: str) -> np.ndarray | None:
        """Flat cells whose outputs input layer ``name`` changed in this update (None: the
        layer is absent, was not updated, or does not report cells)."""
        self._input(name)
        return self._changed.get(name)

    def _input(self, name: str) -> MapLayer | None:
        reader = self._reader
        if reader is not None and name not in reader.declared:
            raise KeyError(
                f"layer {reader.name!r} reads {name!r} without declaring it in its inputs "
                f"{reader.inputs} or optional_inputs {reader.optional_inputs}"
            )
        return self._layers.get(name)


class MapLayer(Protocol):
    """What the Mapper calls on a layer (declarations: see the module docstring)."""

    def integrate(self, ctx: ScanContext) -> np.ndarray | None:
        """Update from one scan (or from the flushed changes of deferred inputs)."""
        ...

    def outputs(self) -> Mapping[str, np.ndarray]:
        """The layer's arrays by name (views)."""
        ...

    def reset(self) -> None:
        """Forget everything."""
        ...

    @property
    def nbytes(self) -> int:
        """Bytes held."""
        ...


_PROTOCOL = ("integrate", "outputs", "reset", "nbytes")


# ---------------------------------------------------------------------- registry
@dataclass(frozen=True)
class LayerSpec:
    """One registered layer.

    Attributes:
        name: Layer name: the key in ``Mapper.layers`` and the Mapper attribute.
        cls: The layer class (with a ``from_config(section, cfg, grid2d)`` classmethod).
        section: Its ``MapperConfig`` section, or None.
        config: The pydantic model of that section, or None.
    """

    name: str
    cls: type
    section: str | None
    config: type[BaseModel] | None


_REGISTRY: dict[str, LayerSpec] = {}  # the one table of layers, written by register_layer


def register_layer(name: str, *, section: str | None = None, config: type | None = None):
    """Class decorator: register a layer under ``name``, with its ``MapperConfig``
    section ``section`` validated by the pydantic model ``config`` (``extra="forbid"``).

    Registering the same class again (a re-imported module) replaces the entry.

    Raises:
        ValueError: for a bad name, a name or section taken by another layer, a section
            that clashes with a ``MapperConfig`` field of another type, or a class
            without ``from_config``, ``integrate``, ``outputs`` or ``reset``.
    """
    from pydantic import BaseModel

    from offroad.mapping.config import MapperConfig

    if not name.isidentifier() or name.startswith("_"):
        raise ValueError(f"layer name must be a public identifier, got {name!r}")
    if (section is None) != (config is None):
        raise ValueError(f"layer {name!r}: give section and config together")
    if section is not None:
        if not section.isidentifier() or section.startswith("_"):
            raise ValueError(f"layer {name!r}: section must be a public identifier: {section!r}")
        if not (isinstance(config, type) and issubclass(config, BaseModel)):
            raise ValueError(f"layer {name!r}: config must be a pydantic model, got {config!r}")
        if config.model_config.get("extra") != "forbid":
            raise ValueError(f"layer {name!r}: config {config.__name__} must forbid extra keys")
        field = MapperConfig.model_fields.get(section)
        if field is not None and field.annotation is not config:
            raise ValueError(
                f"layer {name!r}: section {section!r} is a MapperConfig field of another type"
            )

    def decorate(cls: type) -> type:
        if not callable(getattr(cls, "from_config", None)):
            raise ValueError(f"layer {name!r}: {cls.__qualname__} has no from_config classmethod")
        missing = [m for m in ("integrate", "outputs", "reset") if not hasattr(cls, m)]
        if missing:
            raise ValueError(f"layer {name!r}: {cls.__qualname__} lacks {missing}")
        for other in _REGISTRY.values():
            if _same_class(other.cls, cls):
                continue
            if other.name == name:
                raise ValueError(f"layer name {name!r} is taken by {other.cls.__qualname__}")
            if section is not None and other.section == section:
                raise ValueError(f"section {section!r} is taken by layer {other.name!r}")
        for key in [k for k, v in _REGISTRY.items() if _same_class(v.cls, cls)]:
            del _REGISTRY[key]
        _REGISTRY[name] = LayerSpec(name, cls, section, config)
        return cls

    return decorate


def unregister_layer(name: str) -> None:
    """Remove a registered layer (a no-op for an unknown name)."""
    _REGISTRY.pop(name, None)


def _same_class(a: type, b: type) -> bool:
    return a is b or (a.__module__, a.__qualname__) == (b.__module__, b.__qualname__)


def _load_builtins() -> None:
    for module in BUILTIN_MODULES:
        importlib.import_module(module)


def registered_layers() -> tuple[LayerSpec, ...]:
    """Every registered layer: the built-in ones in the order of :data:`BUILTIN_MODULES`
    (and of their classes there), then the others in registration order."""
    _load_builtins()
    specs = list(_REGISTRY.values())
    rank = {m: k for k, m in enumerate(BUILTIN_MODULES)}
    return tuple(
        sorted(specs, key=lambda s: rank.get(s.cls.__module__, len(rank)))  # stable
    )


def is_registered(name: str) -> bool:
    """Whether a layer is registered under ``name`` (built-in layers included)."""
    _load_builtins()
    return name in _REGISTRY


def layer_sections() -> dict[str, type[BaseModel]]:
    """Section name -> pydantic model of every registered layer that has a section (the
    built-in layers loaded first, so their sections validate before any layer is built)."""
    _load_builtins()
    return {s.section: s.config for s in _REGISTRY.values() if s.section is not None}


def build_layers(cfg: MapperConfig, grid2d: GridSpec) -> dict[str, MapLayer]:
    """Every registered layer that ``cfg`` enables, by name (a section that ``cfg`` lacks,
    registered after ``cfg`` was made, takes its defaults)."""
    layers = {}
    for spec in registered_layers():
        section = None
        if spec.section is not None:
            section = getattr(cfg, spec.section, None)
            if section is None:
                section = spec.config()
        layer = spec.cls.from_config(section, cfg, grid2d)
        if layer is not None:
            layers[spec.name] = layer
    return layers


# ---------------------------------------------------------------------- ordering
@dataclass(frozen=True)
class LayerNode:
    """A layer in a Mapper, with its declarations (see the module docstring).

    Attributes:
        reads: The inputs present in the Mapper.
        declared: ``inputs`` and ``optional_inputs``.
        readers: The layers that read this one, in update order.
        per_scan: Called for every scan (False for a deferred layer whose inputs are all
            deferred: it is fed by their flushes).
    """

    name: str
    layer: MapLayer
    inputs: tuple[str, ...]
    optional_inputs: tuple[str, ...]
    reads: tuple[str, ...]
    declared: frozenset[str]
    readers: tuple[str, ...]
    needs_ground: bool
    needs_returns: bool
    needs_labels: bool
    concurrent: bool
    deferred: bool
    per_scan: bool


def order_layers(layers: Mapping[str, MapLayer]) -> tuple[LayerNode, ...]:
    """The layers in update order: every layer after the layers it reads, the order of
    ``layers`` where that leaves it open.

    Raises:
        ValueError: for a layer that lacks a protocol member, a missing input, a cycle, a
            non-deferred layer that reads a deferred one, or a concurrent layer that reads
            or is read.
    """
    decl = {}
    for name, layer in layers.items():
        missing = [m for m in _PROTOCOL if not hasattr(layer, m)]
        if missing:
            raise ValueError(
                f"layer {name!r} ({type(layer).__qualname__}) does not implement {missing}"
            )
        inputs = tuple(getattr(layer, "inputs", ()))
        optional = tuple(getattr(layer, "optional_inputs", ()))
        for inp in inputs:
            if inp not in layers:
                raise ValueError(
                    f"layer {name!r} reads layer {inp!r}, which this Mapper does not have "
                    f"(layers: {sorted(layers)})"
                )
        reads = tuple(n for n in inputs + optional if n in layers)
        decl[name] = (inputs, optional, reads)

    # Kahn's algorithm, the ready layers in the order of ``layers``
    position = {name: k for k, name in enumerate(decl)}
    waiting = {name: set(d[2]) for name, d in decl.items()}
    readers: dict[str, list[str]] = {name: [] for name in decl}
    for name, (_, _, reads) in decl.items():
        for inp in reads:
            readers[inp].append(name)
    ready = [(position[name], name) for name, w in waiting.items() if not w]
    heapq.heapify(ready)
    order = []
    while ready:
        _, name = heapq.heappop(ready)
        order.append(name)
        for r in readers[name]:
            waiting[r].discard(name)
            if not waiting[r]:
                heapq.heappush(ready, (position[r], r))
    if len(order) < len(decl):
        raise ValueError(
            f"map layers read each other in a cycle (each reads the next): {_cycle(waiting)}"
        )

    rank = {name: k for k, name in enumerate(order)}
    nodes = []
    for name in order:
        layer = layers[name]
        inputs, optional, reads = decl[name]
        deferred = bool(getattr(layer, "deferred", False))
        concurrent = bool(getattr(layer, "concurrent", False))
        needs_returns = bool(getattr(layer, "needs_returns", False))
        needs_ground = needs_returns or bool(getattr(layer, "needs_ground", False))
        for inp in reads:
            if getattr(layers[inp], "deferred", False) and not deferred:
                raise ValueError(
                    f"layer {name!r} reads the deferred layer {inp!r}, so it must be deferred"
                )
        if concurrent and (inputs or optional or readers[name] or needs_ground or deferred):
            raise ValueError(
                f"layer {name!r} is concurrent: it may read only the scan and the pose, be "
                "read by no layer, and not be deferred"
            )
        all_deferred = bool(reads) and all(getattr(layers[n], "deferred", False) for n in reads)
        nodes.append(
            LayerNode(
                name=name,
                layer=layer,
                inputs=inputs,
                optional_inputs=optional,
                reads=reads,
                declared=frozenset(inputs + optional),
                readers=tuple(sorted(readers[name], key=rank.__getitem__)),
                needs_ground=needs_ground,
                needs_returns=needs_returns,
                needs_labels=bool(getattr(layer, "needs_labels", False)),
                concurrent=concurrent,
                deferred=deferred,
                per_scan=not (deferred and all_deferred),
            )
        )
    return tuple(nodes)


def _cycle(waiting: dict[str, set[str]]) -> str:
    """One cycle among the layers still waiting for an input, ``a -> b -> a`` (a reads b)."""
    stuck = {n: w for n, w in waiting.items() if w}
    path = [min(stuck)]
    while True:
        nxt = min(stuck[path[-1]])
        if nxt in path:
            return " -> ".join(path[path.index(nxt) :] + [nxt])
        path.append(nxt)
