# SPDX-License-Identifier: Apache-2.0
"""benchmarks/gpu_kernel_cache.sh: Warp's compiled kernels travel in parts from one machine's cache to another's."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "gpu_kernel_cache.sh"

pytestmark = pytest.mark.skipif(shutil.which("xz") is None or shutil.which("split") is None,
                                reason="needs xz and split")


def _run(verb, **env):
    return subprocess.run(["bash", str(SCRIPT), verb], env={**os.environ, **{k: str(v) for k, v in env.items()}},
                          capture_output=True, text=True)


def _fake_cache(root: Path) -> dict:
    files = {
        "1.19.0/wp_mod_a1/wp_mod_a1.sm90.cubin": os.urandom(150_000),  # incompressible: several parts
        "1.19.0/wp_mod_a1/wp_mod_a1.sm90.meta": b'{"shared_memory_bytes": 0}',
        "1.19.0/wp_mod_a1/wp_mod_a1.cu": b"// generated source, left behind",
        "1.19.0/wp_mod_b2/wp_mod_b2.o": b"\x7fELF cpu object",
        "1.19.0/wp_mod_b2/wp_mod_b2.meta": b"{}",
    }
    for rel, data in files.items():
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_bytes(data)
    return files


def test_save_then_load_restores_the_binaries_and_leaves_sources_behind(tmp_path):
    src, out, dst = tmp_path / "src" / "warp", tmp_path / "out", tmp_path / "dst" / "warp"
    files = _fake_cache(src)
    saved = _run("save", OUT=out, WARP_CACHE_PATH=src, PART_SIZE="64k")
    assert saved.returncode == 0, saved.stderr
    parts = sorted(out.glob("warpcache.tar.xz.part*"))
    assert len(parts) >= 2 and all(p.stat().st_size <= 64 * 1024 for p in parts)
    loaded = _run("load", WARP_CACHE_PATH=dst, DEVCACHE=out)
    assert loaded.returncode == 0, loaded.stderr
    restored = {str(p.relative_to(dst)): p.read_bytes() for p in dst.rglob("*") if p.is_file()}
    assert restored == {k: v for k, v in files.items() if not k.endswith(".cu")}


def test_missing_cache_or_parts_fail_with_a_message(tmp_path):
    r = _run("save", OUT=tmp_path / "out", WARP_CACHE_PATH=tmp_path / "none")
    assert r.returncode == 1 and "no Warp kernel cache" in r.stderr
    r = _run("load", WARP_CACHE_PATH=tmp_path / "dst", DEVCACHE=tmp_path / "empty")
    assert r.returncode == 1 and "no cache parts" in r.stderr
    assert not (tmp_path / "dst").exists()
    r = _run("frobnicate", OUT=tmp_path / "out")
    assert r.returncode == 2 and "usage" in r.stderr
