import platform
import subprocess
import sys

import pytest

from offroad.envs.allocator import set_mmap_threshold


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's heap settings")
def test_glibc_takes_the_heap_settings():
    # in a child process: the settings are process-wide, and would change the heap of
    # every later test in this one
    script = (
        "from offroad.envs.allocator import release_free_heap, set_mmap_threshold\n"
        "assert set_mmap_threshold(64 << 20)\n"
        "assert set_mmap_threshold(1 << 30)  # above glibc's 32 MiB dynamic ceiling\n"
        "assert release_free_heap()\n"
    )
    subprocess.run([sys.executable, "-c", script], check=True, timeout=120)


@pytest.mark.parametrize("bad", [0, -1])
def test_a_threshold_must_be_positive(bad):
    with pytest.raises(ValueError, match=f"mmap threshold must be > 0 bytes, got {bad}"):
        set_mmap_threshold(bad)
