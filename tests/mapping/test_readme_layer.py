"""The README's "Adding a map layer" example works as written."""

from __future__ import annotations

import re
import sys
import types
from pathlib import Path

import numpy as np

from offroad.mapping.config import MapperConfig
from offroad.mapping.grid import GridSpec
from offroad.mapping.layer import unregister_layer
from offroad.mapping.mapper import Mapper

README = Path(__file__).resolve().parents[2] / "README.md"


def test_readme_layer_example(monkeypatch):
    text = README.read_text()
    section = text[text.index("### Adding a map layer") :]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    # registered under another name, so that it cannot clash with the tests' own toy layer
    code = code.replace('"hits"', '"readme_hits"')
    module = types.ModuleType("my_layers.hits")
    monkeypatch.setitem(sys.modules, "my_layers.hits", module)
    exec(compile(code, str(README), "exec"), module.__dict__)
    try:
        grid = GridSpec((-10.0, -10.0), 0.2, (100, 100))
        mapper = Mapper.from_config(MapperConfig(readme_hits={"enabled": True}), grid)
        points = np.random.default_rng(0).uniform(-5.0, 5.0, (500, 3))
        mapper.update(points, np.array([0.0, 0.0, 1.0]))
        assert int(mapper.readme_hits.hits.sum()) == 500
        assert mapper.nbytes()["readme_hits"] == grid.size * 4
        mapper.reset()
        assert int(mapper.readme_hits.hits.sum()) == 0
    finally:
        unregister_layer("readme_hits")
