"""Intel Embree 4 triangle scenes that share the caller's arrays; first hits of a batch of
rays in one compiled loop.

``embreex``, the maintained Python binding, ships the Embree library but copies a mesh
into it one element at a time through Python indexing: about 0.22 s for a world's
524,000 triangles, a quarter of an ``env.reset()``. Embree's own API takes *shared*
buffers, which cost nothing to hand over. :class:`TriangleScene` binds the few functions
it needs of the library that embreex ships (found beside it and loaded with
:mod:`ctypes`), gives Embree the mesh as shared buffers and calls ``rtcIntersect1`` ray
by ray from a numba loop, as embreex's own loop does: the same scene flags and the same
single-ray query on the same float32 mesh, so the same triangle is hit.

Where that library is not found or is not Embree 4, :func:`triangle_scene` falls back to
embreex's mesh and ray loop (:class:`EmbreexScene`), which answers identically.

Frames are the caller's (the casters pass the world frame, ENU); distances in metres.
"""

from __future__ import annotations

import ctypes
import functools
import glob
import os
import weakref
from dataclasses import dataclass

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

#: ``rtcSetSceneFlags``: ``RTC_SCENE_FLAG_ROBUST`` (``1 << 2`` in ``embree4/rtcore_scene.h``).
SCENE_FLAG_ROBUST = 1 << 2
_GEOMETRY_TYPE_TRIANGLE = 0
_BUFFER_TYPE_INDEX = 0
_BUFFER_TYPE_VERTEX = 1
_FORMAT_UINT3 = 0x5003
_FORMAT_FLOAT3 = 0x9003
_DEVICE_PROPERTY_VERSION = 0
_INVALID_ID = 0xFFFFFFFF
#: ``RTCRayHit`` as 32-bit words: the ray (12: origin, tnear, direction, time, tfar,
#: mask, id, flags), then the hit (Ng, u, v, primID, geomID, instID[1]) and room for an
#: ``instPrimID`` that some builds add; aligned to 16 bytes.
_RAYHIT_WORDS = 24
_PRIM_ID = 17
_ERRORS = {
    1: "unknown error",
    2: "invalid argument",
    3: "invalid operation",
    4: "out of memory",
    5: "unsupported CPU",
    6: "cancelled",
    7: "level zero runtime error",
}


@dataclass(frozen=True)
class EmbreeLibrary:
    """The Embree 4 library that embreex ships, bound with :mod:`ctypes`.

    Attributes:
        lib: The loaded library, with the signatures this module calls.
        intersect1: Address of ``rtcIntersect1`` (passed to the compiled loop).
        version: Embree's version as ``major * 10000 + minor * 100 + patch``.
        path: Where the library was found.
    """

    lib: ctypes.CDLL
    intersect1: int
    version: int
    path: str


def _library_paths() -> list[str]:
    """Embree 4 libraries beside the installed embreex (its wheels' vendored copies:
    ``embreex.libs`` on Linux and Windows, ``embreex/.dylibs`` on macOS)."""
    import embreex

    package = os.path.dirname(embreex.__file__)
    found = []
    for folder in (
        os.path.join(os.path.dirname(package), "embreex.libs"),
        os.path.join(package, ".dylibs"),
        package,
    ):
        for pattern in ("*embree4*.so*", "*embree4*.dylib", "*embree4*.dll"):
            found += sorted(glob.glob(os.path.join(folder, pattern)))
    return found


@functools.cache
def embree_library() -> EmbreeLibrary | None:
    """The bound library (loaded once per process), or None where embreex ships no
    Embree 4 library this module can find and load."""
    try:
        import embreex.rtcore_scene  # noqa: F401  (loads the library it links)

        paths = _library_paths()
    except ImportError:
        return None
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
            _declare(lib)
        except (OSError, AttributeError):
            continue
        device = lib.rtcNewDevice(None)
        if not device:
            continue
        version = int(lib.rtcGetDeviceProperty(device, _DEVICE_PROPERTY_VERSION))
        lib.rtcReleaseDevice(device)
        if 40000 <= version < 50000:
            address = ctypes.cast(lib.rtcIntersect1, ctypes.c_void_p).value
            return EmbreeLibrary(lib, int(address), version, path)
    return None


def _declare(lib: ctypes.CDLL) -> None:
    """The C signatures of the functions used (``embree4/rtcore*.h``)."""
    ptr, uint, size = ctypes.c_void_p, ctypes.c_uint, ctypes.c_size_t
    signatures = {
        "rtcNewDevice": (ptr, [ctypes.c_char_p]),
        "rtcReleaseDevice": (None, [ptr]),
        "rtcGetDeviceError": (ctypes.c_int, [ptr]),
        "rtcGetDeviceProperty": (ctypes.c_ssize_t, [ptr, ctypes.c_int]),
        "rtcNewScene": (ptr, [ptr]),
        "rtcSetSceneFlags": (None, [ptr, ctypes.c_int]),
        "rtcCommitScene": (None, [ptr]),
        "rtcReleaseScene": (None, [ptr]),
        "rtcNewGeometry": (ptr, [ptr, ctypes.c_int]),
        "rtcSetSharedGeometryBuffer": (
            None,
            [ptr, ctypes.c_int, uint, ctypes.c_int, ptr, size, size, size],
        ),
        "rtcCommitGeometry": (None, [ptr]),
        "rtcAttachGeometry": (uint, [ptr, ptr]),
        "rtcReleaseGeometry": (None, [ptr]),
        "rtcIntersect1": (None, [ptr, ptr, ptr]),
    }
    for name, (restype, argtypes) in signatures.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = restype, argtypes


def _checked_mesh(vertices, faces) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices [V, 3] float32, faces [F, 3] integers as given)``, checked: finite
    vertices and face indices inside ``[0, V)`` (Embree reads what the indices point
    at)."""
    v = np.asarray(vertices, dtype=np.float32)
    f = np.asarray(faces)
    if v.ndim != 2 or v.shape[1] != 3:
        raise ValueError(f"vertices must have shape [V, 3], got {v.shape}")
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise ValueError(f"faces must be integers of shape [F, 3], got {f.dtype} {f.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("vertices must be finite (float32)")
    if f.size and (f.min() < 0 or f.max() >= len(v)):
        raise ValueError(
            f"faces must index the {len(v)} vertices, got indices {f.min()}..{f.max()}"
        )
    return v, f


class TriangleScene:
    """One static triangle mesh in its own Embree scene, built on shared buffers.

    Args:
        vertices: ``[V, 3]`` vertex positions, metres (kept as float32, Embree's type).
        faces: ``[F, 3]`` vertex indices of each triangle.
        robust: Embree's robust traversal (``RTC_SCENE_FLAG_ROBUST``).
        library: The bound library (default :func:`embree_library`).

    Raises:
        ValueError: for a malformed mesh (the field and its values in the message).
        RuntimeError: where Embree reports an error while building the scene.
    """

    def __init__(self, vertices, faces, robust: bool = True, library=None) -> None:
        v, f = _checked_mesh(vertices, faces)
        self._library = library or embree_library()
        if self._library is None:
            raise RuntimeError("no Embree 4 library found beside embreex")
        lib = self._library.lib
        # Embree reads each vertex as 16 bytes: one float of padding after the last
        self._vertices = np.zeros(3 * len(v) + 1, np.float32)
        self._vertices[: 3 * len(v)] = v.ravel()
        self._faces = np.ascontiguousarray(f, dtype=np.uint32)
        self._robust = bool(robust)
        self._device = lib.rtcNewDevice(None)
        self._scene = lib.rtcNewScene(self._device) if self._device else None
        # released with the object, or at exit while the library is still loaded; the
        # finaliser holds the shared buffers, so they outlive the scene that reads them
        self._finalizer = weakref.finalize(
            self, _release, lib, self._scene, self._device, self._vertices, self._faces
        )
        if self._scene:
            lib.rtcSetSceneFlags(self._scene, SCENE_FLAG_ROBUST if robust else 0)
            geometry = lib.rtcNewGeometry(self._device, _GEOMETRY_TYPE_TRIANGLE)
            lib.rtcSetSharedGeometryBuffer(
                geometry,
                _BUFFER_TYPE_VERTEX,
                0,
                _FORMAT_FLOAT3,
                self._vertices.ctypes.data,
                0,
                12,
                len(v),
            )
            lib.rtcSetSharedGeometryBuffer(
                geometry,
                _BUFFER_TYPE_INDEX,
                0,
                _FORMAT_UINT3,
                self._faces.ctypes.data,
                0,
                12,
                len(f),
            )
            lib.rtcCommitGeometry(geometry)
            lib.rtcAttachGeometry(self._scene, geometry)
            lib.rtcReleaseGeometry(geometry)
            lib.rtcCommitScene(self._scene)
        error = lib.rtcGetDeviceError(self._device) if self._device else 4
        if error or not self._scene:
            self.close()
            raise RuntimeError(
                f"Embree could not build the scene of {len(f)} triangles: "
                f"{_ERRORS.get(error, f'error {error}')}"
            )

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """Index of the triangle each ray hits first, ``[N]`` int32 (-1: none).

        Args:
            origins, dirs: ``[N, 3]`` ray origins and directions (float32).
            tmax: ``[N]`` largest distance of each ray, in units of its direction.
        """
        if not self._scene:
            raise RuntimeError("first_hits: the scene is closed")
        return _first_hits(self._library.intersect1, self._scene, *_rays(origins, dirs, tmax))

    def close(self) -> None:
        """Release the scene and its device now (otherwise done when the object is
        collected, or at exit)."""
        self._scene = self._device = None
        self._finalizer()

    def __reduce__(self):
        """Copies and pickles are scenes built again from the same mesh (an Embree scene
        is a handle into this process)."""
        mesh = (self._vertices[:-1].reshape(-1, 3), self._faces.astype(np.int64))
        return (type(self), (*mesh, self._robust))


def _release(lib, scene, device, *buffers) -> None:
    """Release an Embree scene and its device; ``buffers`` (the scene's shared arrays)
    are only held until then."""
    if scene:
        lib.rtcReleaseScene(scene)
    if device:
        lib.rtcReleaseDevice(device)


class EmbreexScene:
    """:class:`TriangleScene`'s interface on embreex's own mesh and ray loop (the mesh
    copied into Embree element by element)."""

    def __init__(self, vertices, faces, robust: bool = True) -> None:
        from embreex import mesh_construction, rtcore_scene

        v, f = _checked_mesh(vertices, faces)
        self._args = (v, f, bool(robust))
        self._scene = rtcore_scene.EmbreeScene(robust=bool(robust))
        self._mesh = mesh_construction.TriangleMesh(
            self._scene, np.ascontiguousarray(v), np.ascontiguousarray(f, dtype=np.int32)
        )

    def first_hits(self, origins: np.ndarray, dirs: np.ndarray, tmax: np.ndarray) -> np.ndarray:
        """As :meth:`TriangleScene.first_hits`."""
        origins, dirs, tmax = _rays(origins, dirs, tmax)
        return self._scene.run(origins, dirs, dists=tmax.copy(), query="INTERSECT")

    def close(self) -> None:
        """Nothing to release by hand (embreex releases on garbage collection)."""

    def __reduce__(self):
        """As :meth:`TriangleScene.__reduce__`."""
        return (type(self), self._args)


def triangle_scene(vertices, faces, robust: bool = True) -> TriangleScene | EmbreexScene:
    """A :class:`TriangleScene`, or an :class:`EmbreexScene` where the library embreex
    ships cannot be bound."""
    if embree_library() is None:
        return EmbreexScene(vertices, faces, robust)
    return TriangleScene(vertices, faces, robust)


def _rays(origins, dirs, tmax):
    """The rays as C-contiguous float32 ``[N, 3]``, ``[N, 3]``, ``[N]``, shapes checked."""
    o = np.ascontiguousarray(origins, dtype=np.float32)
    d = np.ascontiguousarray(dirs, dtype=np.float32)
    t = np.ascontiguousarray(tmax, dtype=np.float32)
    if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape or t.shape != o.shape[:1]:
        raise ValueError(
            f"origins and dirs must be [N, 3] and tmax [N], got {o.shape}, {d.shape}, {t.shape}"
        )
    return o, d, t


@intrinsic
def _call3(typingctx, fn, a, b):
    """Call the C function ``void fn(void *a, void *b, void *c)`` at address ``fn`` with
    addresses ``a``, ``b`` and ``c = NULL`` (integers)."""
    if not all(isinstance(t, types.Integer) for t in (fn, a, b)):
        return None

    def codegen(context, builder, signature, args):
        pointer = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.VoidType(), [pointer, pointer, pointer])
        callee = builder.inttoptr(args[0], fnty.as_pointer())
        builder.call(
            callee,
            [
                builder.inttoptr(args[1], pointer),
                builder.inttoptr(args[2], pointer),
                ir.Constant(pointer, None),
            ],
        )
        return context.get_dummy_value()

    return types.void(fn, a, b), codegen


@numba.njit(cache=True, nogil=True)
def _first_hits(intersect1, scene, origins, dirs, tmax):
    """``rtcIntersect1`` (at address ``intersect1``) on ``scene`` for each ray: the
    triangle hit first, ``[N]`` int32, -1 for none. The ray record is filled as
    embreex fills it (tnear 0, time 0, every mask bit, no flags)."""
    n = origins.shape[0]
    out = np.empty(n, np.int32)
    raw = np.zeros(_RAYHIT_WORDS + 4, np.uint32)
    start = ((16 - raw.ctypes.data % 16) % 16) // 4
    word = raw[start : start + _RAYHIT_WORDS]
    real = word.view(np.float32)
    address = word.ctypes.data
    for i in range(n):
        real[0] = origins[i, 0]
        real[1] = origins[i, 1]
        real[2] = origins[i, 2]
        real[3] = 0.0
        real[4] = dirs[i, 0]
        real[5] = dirs[i, 1]
        real[6] = dirs[i, 2]
        real[7] = 0.0
        real[8] = tmax[i]
        word[9] = _INVALID_ID
        word[10] = 0
        word[11] = 0
        word[_PRIM_ID] = _INVALID_ID
        word[_PRIM_ID + 1] = _INVALID_ID
        word[_PRIM_ID + 2] = _INVALID_ID
        _call3(intersect1, scene, address)
        prim = word[_PRIM_ID]
        out[i] = -1 if prim == _INVALID_ID else np.int32(prim)
    return out
