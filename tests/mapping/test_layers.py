"""Map layers as plugins: a registered layer through MapperConfig and Mapper, the update
order from the declared inputs, and the errors for layers that cannot be ordered."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.layer import build_layers, register_layer, registered_layers
from offroad.mapping.mapper import Mapper

GRID = GridSpec((-15.0, -15.0), 0.2, (150, 150))
SMALL = {"voxels": {"shape": (60, 60, 16)}, "occupancy": {"max_range": 20.0}}


class HitsConfig(BaseModel):
    """``hits`` section: the toy hit counter."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    enabled: bool = False
    saturate: int = Field(65535, ge=1, le=65535)


@register_layer("hits", section="hits", config=HitsConfig)
class HitCounter:
    """Hit returns per 2D cell, saturating (a toy layer: one class, one config entry)."""

    def __init__(self, grid: GridSpec, saturate: int = 65535):
        self.grid = grid
        self.saturate = saturate
        self._hits = np.zeros(grid.shape, np.uint16)

    @classmethod
    def from_config(cls, section: HitsConfig, cfg, grid2d: GridSpec):
        return cls(grid2d, section.saturate) if section.enabled else None

    def integrate(self, ctx) -> np.ndarray:
        scan = ctx.scan
        idx, ok = self.grid.world_to_index(scan.points_world[scan.hit])
        cells = np.ravel_multi_index(tuple(idx[ok].T), self.grid.shape)
        flat = self._hits.reshape(-1)
        counts = flat.astype(np.int64) + np.bincount(cells, minlength=flat.size)
        flat[:] = np.minimum(counts, self.saturate)
        return np.unique(cells)

    def outputs(self) -> dict[str, np.ndarray]:
        return {"hits": self._hits}

    def reset(self) -> None:
        self._hits[:] = 0

    @property
    def nbytes(self) -> int:
        return int(self._hits.nbytes)


class Busy:
    """Cells with at least ``k`` hits, from the hit counter of the same scan."""

    inputs = ("hits",)

    def __init__(self, k: int):
        self.k = k
        self.mask = np.zeros(GRID.shape, bool)
        self.seen: list[int] = []

    def integrate(self, ctx):
        self.seen.append(int(ctx.changed("hits").size))
        self.mask[:] = ctx.outputs("hits")["hits"] >= self.k
        return None

    def outputs(self):
        return {"busy": self.mask}

    def reset(self):
        self.mask[:] = False

    @property
    def nbytes(self):
        return int(self.mask.nbytes)


def expected_hits(scans, saturate=65535):
    hits = np.zeros(GRID.shape, np.int64)
    for pts, _, hit, _ in scans:
        idx, ok = GRID.world_to_index(pts[hit])
        np.add.at(hits, tuple(idx[ok].T), 1)
        hits = np.minimum(hits, saturate)
    return hits


def scans(lidar, n=2):
    d = lidar.beam_directions(16, 360, -25, 15)
    rock = ((2.0, -1.0, 0.0), (3.0, 0.0, 0.8), lidar.ROCK)
    out = []
    for k in range(n):
        origin = np.array([0.3 * k, 0.1 * k, 0.7])
        pts, lab, hit = lidar.cast(
            origin, d, planes=[((0, 0, 1), 0.0, lidar.TERRAIN)], boxes=[rock], max_range=20.0
        )
        out.append((pts, lab, hit, origin))
    return out


def test_a_registered_layer_is_configured_updated_reset_and_counted(lidar):
    cfg = MapperConfig.model_validate({**SMALL, "hits": {"enabled": True, "saturate": 40}})
    assert cfg.hits == HitsConfig(enabled=True, saturate=40)
    assert MapperConfig().hits == HitsConfig()  # absent: the section's defaults
    assert Mapper.from_config(MapperConfig.model_validate(SMALL), GRID).hits is None  # off
    m = Mapper.from_config(cfg, GRID)
    assert m.hits is m.layers["hits"] and m.occupancy2d is not None
    data = scans(lidar)
    for pts, lab, hit, origin in data:
        stats = m.update(pts, origin, labels=lab, hit=hit)
        assert "hits" in stats.timings_s
    want = expected_hits(data, saturate=40)
    assert want.max() == 40 and (want > 0).sum() > 100
    np.testing.assert_array_equal(m.hits.outputs()["hits"], want)
    assert m.nbytes()["hits"] == GRID.size * 2
    # the built-in layers' outputs: named views, the occupancy state kept for its readers
    occ = m.occupancy2d.outputs()
    assert list(occ) == ["logodds", "observed", "state"] and (occ["state"] == 1).any()
    np.testing.assert_array_equal(occ["state"], m.occupancy2d.state())
    np.testing.assert_array_equal(m.elevation.outputs()["count"], m.elevation.count)
    assert all(len(layer.outputs()) for layer in m.layers.values())
    with pytest.raises(KeyError, match="no output 'height'"):
        m.elevation.outputs()["height"]
    m.reset()
    assert not m.hits.outputs()["hits"].any() and not m.occupancy2d.known().any()


def test_layer_sections_are_validated_and_unknown_keys_named(tmp_path):
    with pytest.raises(ValidationError, match="bogus"):
        MapperConfig.model_validate({"bogus": {}})
    with pytest.raises(ValidationError, match=r"hits\.saturate"):
        MapperConfig.model_validate({"hits": {"saturate": 0}})
    path = tmp_path / "mapper.yaml"
    path.write_text("hits:\n  enabled: true\noccupancy:\n  max_range: 30.0\n")
    cfg = MapperConfig.from_yaml(path)
    assert cfg.hits.enabled and cfg.occupancy.max_range == 30.0
    assert MapperConfig.model_validate(cfg.model_dump()) == cfg
    path.write_text("hits:\n  enabeld: true\noccupancy:\n  p_hit: 1.5\n")
    with pytest.raises(ValueError, match=r"mapper\.yaml.*occupancy\.p_hit.*hits\.enabeld"):
        MapperConfig.from_yaml(path)


def test_registering_a_clashing_layer_is_an_error():
    class Loose(BaseModel):
        enabled: bool = False

    class Other(HitCounter):
        pass

    with pytest.raises(ValueError, match="taken"):
        register_layer("hits", section="other_hits", config=HitsConfig)(Other)
    with pytest.raises(ValueError, match="taken"):
        register_layer("other_hits", section="hits", config=HitsConfig)(Other)
    with pytest.raises(ValueError, match="another type"):
        register_layer("threads_layer", section="threads", config=HitsConfig)
    with pytest.raises(ValueError, match="forbid"):
        register_layer("loose", section="loose", config=Loose)
    names = {s.name: s.cls for s in registered_layers()}
    assert names["hits"] is HitCounter and "other_hits" not in names and "loose" not in names


def test_layers_update_after_the_layers_they_read(lidar):
    cfg = MapperConfig.model_validate(SMALL)
    busy = Busy(k=3)
    m = Mapper.from_config(cfg, GRID, layers={"busy": busy, "hits": HitCounter(GRID)})
    assert list(m.layers) == ["hits", "busy"]
    data = scans(lidar)
    for pts, lab, hit, origin in data:
        m.update(pts, origin, labels=lab, hit=hit)
    np.testing.assert_array_equal(busy.mask, expected_hits(data) >= 3)
    assert len(busy.seen) == 2 and min(busy.seen) > 100
    # the built-in layers: every one after those it reads
    order = list(Mapper.from_config(MapperConfig(), GRID).layers)
    assert set(order) == {
        "occupancy2d",
        "voxels",
        "elevation",
        "dropoff",
        "semantics2d",
        "traversability",
        "costmap",
    }
    for reader, inputs in (
        ("dropoff", ("elevation", "occupancy2d")),
        ("traversability", ("elevation", "occupancy2d", "semantics2d", "dropoff")),
        ("costmap", ("traversability",)),
    ):
        assert all(order.index(i) < order.index(reader) for i in inputs)


class Reads:
    """A layer that reads ``inputs`` (and maybe undeclared ones)."""

    def __init__(self, *inputs, reads_also=(), **declared):
        self.inputs = inputs
        self.reads_also = reads_also
        for k, v in declared.items():
            setattr(self, k, v)

    def integrate(self, ctx):
        for name in self.inputs + self.reads_also:
            ctx.outputs(name)

    def outputs(self):
        return {}

    def reset(self):
        pass

    nbytes = 0


def test_layers_that_cannot_be_ordered_are_errors(lidar):
    cfg = MapperConfig.model_validate(SMALL)
    with pytest.raises(ValueError, match="'busy' reads layer 'hits'"):
        Mapper.from_config(cfg, GRID, layers={"busy": Busy(1)})
    with pytest.raises(ValueError, match="cycle.*a -> b -> a"):
        Mapper.from_config(cfg, GRID, layers={"a": Reads("b"), "b": Reads("a"), "c": Reads()})
    with pytest.raises(ValueError, match="does not implement"):
        Mapper.from_config(cfg, GRID, layers={"x": object()})
    with pytest.raises(ValueError, match="concurrent"):
        Mapper.from_config(
            cfg, GRID, layers={"h": HitCounter(GRID), "c": Reads("h", concurrent=True)}
        )
    deferred = MapperConfig.model_validate({**SMALL, "traversability": {"deferred": True}})
    layers = build_layers(deferred, GRID)
    assert layers["traversability"].deferred and layers["costmap"].deferred
    with pytest.raises(ValueError, match="'late' reads the deferred layer 'traversability'"):
        Mapper.from_config(deferred, GRID, layers={**layers, "late": Reads("traversability")})
    # a read of a layer that was not declared
    m = Mapper.from_config(cfg, GRID, layers={"h": HitCounter(GRID), "r": Reads(reads_also=("h",))})
    pts, lab, hit, origin = scans(lidar, n=1)[0]
    with pytest.raises(KeyError, match="'r' reads 'h' without declaring it"):
        m.update(pts, origin, labels=lab, hit=hit)
    with pytest.raises(AttributeError, match="no attribute or layer 'nonsense'"):
        m.nonsense  # noqa: B018
