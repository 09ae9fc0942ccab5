#!/usr/bin/env python3
"""CI's cache of build outputs, as hosted CI systems keep one (a folder kept between runs,
keyed by what decides the dependencies' builds): `restore` copies the dependencies' artefacts
into a clean clone's empty `target/`, `save` copies them back, leaving out everything built
from the workspace's own sources. Cargo still fingerprints every unit, so a stale or
corrupted entry costs a rebuild, never a wrong result; without a cache CI builds everything,
as on a fresh machine.

Usage: ci-cache.py restore|save CACHE_ROOT KEY
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
PROFILE_DIRS = ["release"]


def workspace_artifact(dep_info: Path) -> bool:
    """Whether the unit behind `dep_info` was built from a file of this workspace."""
    try:
        first = dep_info.read_text(errors="replace").split("\n", 1)[0]
    except OSError:
        return False
    # Cargo names a workspace member's sources relative to the workspace, a dependency's by
    # their absolute path (the registry's, a git checkout's).
    sources = first.split(": ", 1)[1].split() if ": " in first else []
    return any(not src.startswith("/") or src.startswith(str(ROOT) + os.sep) for src in sources)


def dependency_files(target: Path):
    """The build's files that are the dependencies' own: relative paths under `target/`.
    Left out: what was built from the workspace's sources (it changes every run, and its
    paths name this clone), the final binaries, examples, incremental state, docs and the
    Python venv."""
    members = workspace_members()
    for profile in PROFILE_DIRS:
        base = target / profile
        deps = base / "deps"
        workspace_stems = set()
        if deps.is_dir():
            workspace_stems = {i.stem for i in deps.glob("*.d") if workspace_artifact(i)}
        for sub in ("deps", "build", ".fingerprint"):
            root = base / sub
            if not root.is_dir():
                continue
            for entry in root.iterdir():
                if sub == "deps":
                    stem = entry.name.split(".", 1)[0]
                    stem = stem[3:] if stem.startswith("lib") and stem[3:] in workspace_stems else stem
                    if stem in workspace_stems:
                        continue
                elif entry.name.rsplit("-", 1)[0] in members:
                    continue
                if entry.is_dir():
                    for f in entry.rglob("*"):
                        if f.is_file() and not f.is_symlink():
                            yield f.relative_to(target)
                elif entry.is_file():
                    yield entry.relative_to(target)


def workspace_members() -> set:
    out = subprocess.run(
        ["cargo", "metadata", "--no-deps", "--format-version", "1"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout
    return {p["name"] for p in json.loads(out)["packages"]}


def main() -> int:
    if len(sys.argv) != 4 or sys.argv[1] not in ("restore", "save"):
        print(__doc__, file=sys.stderr)
        return 2
    action, cache_root, key = sys.argv[1], Path(sys.argv[2]), sys.argv[3]
    entry = cache_root / key
    target = ROOT / "target"
    if action == "restore":
        if not (entry / "target").is_dir():
            print(f"ci-cache: no entry {key}: building everything")
            return 0
        if target.exists() and any(target.iterdir()):
            print("ci-cache: target/ is not empty: not restoring over it")
            return 0
        shutil.rmtree(target, ignore_errors=True)
        subprocess.run(["cp", "-a", "--reflink=auto", str(entry / "target"), str(target)], check=True)
        print(f"ci-cache: restored the dependencies' build from {entry}")
        return 0
    # save: a fresh copy of the dependencies' files (mtimes kept: cargo compares them), then
    # the old entries go.
    staging = cache_root / (key + ".new")
    shutil.rmtree(staging, ignore_errors=True)
    files = 0
    for rel in dependency_files(target):
        dest = staging / "target" / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(target / rel, dest)
        files += 1
    shutil.rmtree(entry, ignore_errors=True)
    staging.rename(entry)
    for old in cache_root.iterdir():
        if old.name != key:
            shutil.rmtree(old, ignore_errors=True)
    print(f"ci-cache: saved {files} files of the dependencies' build to {entry}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
