"""benchmarks/gpu_bundle.sh's cut of the GPU pack: the base and warp streams laid end to end over
parts that each fit the device tool's carry beside the working tree, and joined back unchanged.
Only the RESPLIT path runs here (the full pack downloads warp); small streams and a large
SPARE_MIB make the parts small, so a stream spans several of them."""
import lzma
import os
import subprocess
from pathlib import Path

import pytest

from mjxfoot.paths import CHECKOUT

SCRIPT = CHECKOUT / "benchmarks" / "gpu_bundle.sh"
MIB = 1024 * 1024


def _resplit(repo: Path, spare_mib: int) -> None:
    env = dict(os.environ, RESPLIT="1", SPARE_MIB=str(spare_mib))
    subprocess.run(["bash", str(SCRIPT)], cwd=repo, env=env, check=True, capture_output=True)


def _joined(repo: Path, name: str) -> bytes:
    n = int((repo / ".devpack1" / f"{name}.parts").read_text())
    pieces = [next(repo.glob(f".devpack*/{name}.{i}")) for i in range(1, n + 1)]
    return b"".join(p.read_bytes() for p in pieces)


@pytest.fixture()
def repo(tmp_path):
    if subprocess.run(["git", "--version"], capture_output=True).returncode != 0:
        pytest.skip("git is not installed")
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    return tmp_path


def test_a_pack_is_cut_to_fit_and_joins_back_unchanged(repo):
    base = lzma.compress(os.urandom(1_500_000))
    warp = lzma.compress(os.urandom(2_500_000))
    # an older pack: the base whole in .devpack1, warp in two pieces
    (repo / ".devpack1").mkdir()
    (repo / ".devpack2").mkdir()
    (repo / ".devpack1" / "base.tar.xz").write_bytes(base)
    (repo / ".devpack1" / "warp.1").write_bytes(warp[:1_000_000])
    (repo / ".devpack2" / "warp.2").write_bytes(warp[1_000_000:])
    (repo / ".devpack1" / "warp.parts").write_text("2\n")
    with open(repo / ".git" / "info" / "exclude", "a") as f:  # as the pack's first cut left it
        f.write("/.devpack1/\n/.devpack2/\n")

    _resplit(repo, spare_mib=63)  # each part at most 1 MiB less the (empty) tree
    parts = sorted(repo.glob(".devpack*"))
    assert len(parts) == 4  # 4.0 MB over 1 MiB parts
    for part in parts:
        assert sum(f.stat().st_size for f in part.iterdir()) <= MIB + 16, part
    assert not (repo / ".devpack1" / "base.tar.xz").exists()
    assert _joined(repo, "base") == base and _joined(repo, "warp") == warp
    # the base spans the first two parts, and warp starts where it ends
    assert (repo / ".devpack2" / "base.2").exists() and (repo / ".devpack2" / "warp.1").exists()
    exclude = (repo / ".git" / "info" / "exclude").read_text().split()
    assert all(f"/{p.name}/" in exclude for p in parts)

    _resplit(repo, spare_mib=62)  # cut again from the new layout, into larger parts
    assert len(list(repo.glob(".devpack*"))) == 2
    assert _joined(repo, "base") == base and _joined(repo, "warp") == warp
