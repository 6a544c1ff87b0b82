"""Removes from the image's venv the parts of SciPy the gateway never imports, then proves the gateway runs.

Run by docker/Dockerfile's builder stage with the image's own interpreter:
    /opt/thermal-gateway/bin/python docker/prune-venv.py
The gateway uses scipy.ndimage only (connected components, filters); scipy.ndimage needs scipy.special
and scipy._lib. The other subpackages (optimize, linalg, sparse, stats, io, signal, ...) are about 65 MB
of the image. After removing them the script imports every gateway module and runs the code paths that
use SciPy (every reference detector and `presence`, the synthetic source, a teach-in, the profile check
of every shipped profile), so a later change that imports another SciPy subpackage fails the build here,
naming the module, instead of failing in a plant.
"""

from __future__ import annotations

import importlib
import importlib.util
import pkgutil
import shutil
import subprocess
import sys
from pathlib import Path

KEEP_SCIPY = {"_lib", "ndimage", "special"}  # and scipy's own top-level files
EXTRAS_PACKAGES = {"cv2", "asyncua", "paho", "PIL"}  # opencv, plant and tools extras (pyproject.toml)


def prune() -> int:
    import scipy

    root = Path(scipy.__file__).parent
    freed = 0
    for sub in sorted(root.iterdir()):
        if sub.is_dir() and not sub.name.startswith("__") and sub.name not in KEEP_SCIPY:
            freed += sum(f.stat().st_size for f in sub.rglob("*") if f.is_file())
            shutil.rmtree(sub)
    return freed


def exercise(profiles: Path) -> None:
    import gateway

    for mod in pkgutil.walk_packages(gateway.__path__, "gateway."):
        if mod.name.endswith(".__main__"):  # runs the command line when imported
            continue
        try:
            importlib.import_module(mod.name)
        except ImportError as err:
            root = (err.name or "").split(".")[0]
            if root in EXTRAS_PACKAGES and importlib.util.find_spec(root) is None:
                continue  # an extra this image was built without (its profile keys say so at `check`)
            raise SystemExit(f"prune-venv: {mod.name} does not import in the image: {err}") from None
    cli = [sys.executable, "-m", "gateway"]
    checks = [
        [*cli, "check", "-q", *sorted(str(p) for p in profiles.glob("*.yaml"))],
        [*cli, "eval", "synthetic:cobot-approach", "--detector", "presence,motion,regions,hybrid",
         "--teach-frames", "200"],
        [*cli, "eds"],
    ]
    for cmd in checks:
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            raise SystemExit(f"prune-venv: {' '.join(cmd[2:])} failed in the pruned venv "
                             f"(exit {done.returncode}):\n{done.stderr[-2000:]}")


def main() -> int:
    freed = prune()
    exercise(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("profiles"))
    print(f"prune-venv: removed {freed / 1e6:.1f} MB of unused SciPy subpackages; the gateway runs without them")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
