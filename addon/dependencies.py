"""The Python packages the add-on needs beyond Blender's own: the manifest's ``wheels``.

Where they are installed (Blender installs an enabled extension's wheels; pip installs
requirements.txt into the development venv) they import as usual.  Where they are not (a real
Blender running a source checkout, or a farm worker's ``blender --factory-startup`` running the
installed extension's batch.py), they import from the wheel files in the add-on's own ``wheels/``
folder: the extension package holds them there, and ``python3 build.py build`` puts them there in
a checkout.  A pure-Python wheel is a zip that Python imports from directly.
"""
from __future__ import annotations

import importlib
import sys
from pathlib import Path

WHEELS = Path(__file__).resolve().parent / "wheels"


def require(module: str):
    """``import module``, from the add-on's wheels/ folder if it is not installed; ImportError
    that says how to get it otherwise."""
    try:
        return importlib.import_module(module)
    except ImportError as error:
        missing = error
    for wheel in sorted(WHEELS.glob(f"{module}-*-py3-none-any.whl")):
        if str(wheel) not in sys.path:
            sys.path.append(str(wheel))
        try:
            return importlib.import_module(module)
        except ImportError:
            continue
    raise ImportError(f"Silhouette Bake needs the Python package '{module}', which is neither installed nor in "
                      f"{WHEELS}: reinstall the extension (its package carries it), or run 'python3 build.py build' "
                      f"in a source checkout ({missing})", name=module) from missing
