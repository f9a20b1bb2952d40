"""The Embree scenes on shared buffers: the same first hits as embreex's own mesh and ray
loop, checked input, and a scene that can be released."""

from __future__ import annotations

import gc

import numpy as np
import pytest

from offroad.sim.embree import (
    EmbreexScene,
    TriangleScene,
    embree_library,
    triangle_scene,
)
from offroad.sim.world_caster import parts_mesh, scene_mesh

pytestmark = pytest.mark.skipif(
    embree_library() is None, reason="embreex ships no Embree 4 library here"
)


def _rays(world, n: int, rng):
    """Random rays over the world: origins 0-4 m up, any direction, lengths 1-80 m
    (float32), many ending short of any surface."""
    x0, y0, x1, y1 = world.terrain.bounds
    o = np.column_stack([rng.uniform(x0, x1, n), rng.uniform(y0, y1, n), rng.uniform(0.0, 4.0, n)])
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return o.astype(np.float32), d.astype(np.float32), rng.uniform(1, 80, n).astype(np.float32)


@pytest.mark.parametrize("robust", [False, True])
def test_shared_buffer_scene_hits_what_embreex_hits(default_world, robust):
    """On the whole scene (524k triangles) and on the objects alone, every ray's first
    triangle is embreex's, with either traversal."""
    gt = default_world.ground_truth
    parts = [(p.vertices_world, p.faces, p.label) for p in gt.parts]
    o, d, tmax = _rays(default_world, 60_000, np.random.default_rng(1))
    for vertices, faces, *_ in (scene_mesh(gt.terrain, parts), parts_mesh(parts)):
        ours = TriangleScene(vertices, faces, robust=robust).first_hits(o, d, tmax)
        ref = EmbreexScene(vertices, faces, robust=robust).first_hits(o, d, tmax)
        assert np.array_equal(ours, ref)
        assert (ours >= 0).sum() > 1000 and (ours < 0).sum() > 1000  # both exercised


def test_first_hits_on_two_triangles():
    """A unit square of two triangles at z = 0: rays down hit the triangle under them,
    rays too short, pointing away or beside the square hit nothing."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    scene = triangle_scene(vertices, faces)
    o = np.array([[0.8, 0.2, 1], [0.2, 0.8, 1], [0.5, 0.2, 1], [0.5, 0.2, 1], [2, 2, 1]])
    d = np.array([[0, 0, -1], [0, 0, -1], [0, 0, -1], [0, 0, 1], [0, 0, -1]], float)
    tmax = np.array([2.0, 2.0, 0.9, 2.0, 2.0])
    assert scene.first_hits(o, d, tmax).tolist() == [0, 1, -1, -1, -1]
    assert scene.first_hits(o[:0], d[:0], tmax[:0]).shape == (0,)
    empty = TriangleScene(np.zeros((0, 3)), np.zeros((0, 3), int))
    assert empty.first_hits(o, d, tmax).tolist() == [-1] * 5


@pytest.mark.parametrize(
    "vertices, faces, message",
    [
        (np.zeros((3, 2)), [[0, 1, 2]], r"^vertices must have shape \[V, 3\], got \(3, 2\)$"),
        (np.full((3, 3), np.nan), [[0, 1, 2]], r"^vertices must be finite"),
        (
            np.zeros((3, 3)),
            [[0.0, 1, 2]],
            r"^faces must be integers of shape \[F, 3\], got float64",
        ),
        (np.zeros((3, 3)), [[0, 1, 3]], r"^faces must index the 3 vertices, got indices 0\.\.3$"),
        (np.zeros((3, 3)), [[-1, 1, 2]], r"^faces must index the 3 vertices, got indices -1\.\.2$"),
    ],
)
def test_bad_meshes_are_refused_before_embree_reads_them(vertices, faces, message):
    for make in (TriangleScene, EmbreexScene):
        with pytest.raises(ValueError, match=message):
            make(vertices, np.asarray(faces))


def test_bad_rays_and_a_closed_scene_raise():
    scene = TriangleScene(np.eye(3), np.array([[0, 1, 2]]))
    with pytest.raises(ValueError, match=r"^origins and dirs must be \[N, 3\] and tmax \[N\]"):
        scene.first_hits(np.zeros((2, 3)), np.ones((3, 3)), np.ones(2))
    scene.close()
    scene.close()  # twice is harmless
    with pytest.raises(RuntimeError, match="closed"):
        scene.first_hits(np.zeros((1, 3)), np.ones((1, 3)), np.ones(1))


def test_scene_keeps_its_buffers_and_frees_them():
    """The shared buffers are the scene's own copies: changing or dropping the caller's
    arrays changes nothing; many scenes built and dropped leave no growth behind."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    faces = np.array([[0, 1, 2]])
    scene = TriangleScene(vertices, faces)
    vertices[:] = 100.0
    del faces
    gc.collect()
    hit = scene.first_hits(np.array([[0.2, 0.2, 1.0]]), np.array([[0, 0, -1.0]]), np.ones(1) * 2)
    assert hit.tolist() == [0]
    library = embree_library()
    assert library is not None and 40000 <= library.version < 50000

    import psutil

    rng = np.random.default_rng(0)
    big_v = rng.uniform(0, 100, (60_000, 3))
    big_f = rng.integers(0, len(big_v), (120_000, 3))
    process = psutil.Process()
    for _ in range(3):  # warm the allocator
        TriangleScene(big_v, big_f).first_hits(big_v[:10], big_v[:10], np.ones(10))
    gc.collect()
    before = process.memory_info().rss
    for _ in range(30):  # each scene's BVH and buffers are ~10 MB
        TriangleScene(big_v, big_f).first_hits(big_v[:10], big_v[:10], np.ones(10))
    gc.collect()
    assert process.memory_info().rss - before < 60e6


def test_without_the_library_scenes_fall_back_to_embreex(monkeypatch):
    import offroad.sim.embree as embree

    monkeypatch.setattr(embree, "embree_library", lambda: None)
    vertices, faces = np.eye(3), np.array([[0, 1, 2]])
    scene = embree.triangle_scene(vertices, faces)
    assert isinstance(scene, EmbreexScene)
    o, d = np.array([[0.2, 0.2, 2.0]]), np.array([[0.0, 0.0, -1.0]])
    assert scene.first_hits(o, d, np.ones(1) * 5).tolist() == [0]
    with pytest.raises(RuntimeError, match="no Embree 4 library"):
        TriangleScene(vertices, faces)


def test_a_scene_left_open_at_exit_is_released_quietly():
    """Scenes still alive when the interpreter exits (module globals, cycles) are
    released while the library is still loaded: nothing is printed."""
    import subprocess
    import sys

    code = (
        "import numpy as np\n"
        "from offroad.sim.embree import TriangleScene\n"
        "a = TriangleScene(np.eye(3), np.array([[0, 1, 2]]))\n"
        "b = TriangleScene(np.eye(3), np.array([[0, 1, 2]]))\n"
        "b.cycle = b\n"
        "print(a.first_hits(np.array([[0.2, 0.2, 1.0]]), np.array([[0, 0, -1.0]]), np.ones(1)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[0]"
    assert done.stderr == ""


@pytest.mark.parametrize("kind", [TriangleScene, EmbreexScene])
def test_copies_and_pickles_are_scenes_of_their_own(kind):
    """A copy (shallow or deep) or an unpickled scene is built again from the mesh: it
    hits what the original hits, and closing one leaves the other working."""
    import copy
    import pickle

    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    scene = kind(vertices, np.array([[0, 1, 2], [0, 2, 3]]), robust=False)
    o = np.array([[0.8, 0.2, 1.0], [0.2, 0.8, 1.0]])
    d = np.array([[0, 0, -1.0], [0, 0, -1.0]])
    for other in (copy.copy(scene), copy.deepcopy(scene), pickle.loads(pickle.dumps(scene))):
        assert other is not scene
        assert other.first_hits(o, d, np.ones(2) * 2).tolist() == [0, 1]
        other.close()
        assert scene.first_hits(o, d, np.ones(2) * 2).tolist() == [0, 1]
