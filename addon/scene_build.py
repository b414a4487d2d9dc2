"""The core's scene of a bake's occluders, built on a thread of its own while the bake is still
being prepared (bpy-free).

Building the scene of a sculpt of millions of triangles takes seconds and leaves a core idle in
its serial parts (the weld, the edge adjacency, the trees' top levels), while the preparation
after the occluders' export (the sources' mesh checks for selected to active, the targets' texels)
runs in Python on one core and does not need the scene.  The core's build releases the GIL (a
ctypes call), so the two overlap: the scene is started as soon as its triangles are known and
taken when the bake's compute step first needs it.  It is the same scene as one built then.
"""
from __future__ import annotations

import threading

from . import core


class SceneBuild:
    """``core.Scene(vertices, triangles, threads)``, started now on a thread of its own.

    :meth:`take` waits for it and hands it over (or raises what the build raised, as
    ``core.Scene`` would have); :meth:`close` frees a scene that was never taken."""

    def __init__(self, vertices, triangles, threads: int | None = None):
        self._scene = None
        self._error: BaseException | None = None
        self._taken = False
        self._thread = threading.Thread(target=self._build, args=(vertices, triangles, threads),
                                        name="silhouette-bake scene build", daemon=True)
        self._thread.start()

    def _build(self, vertices, triangles, threads) -> None:
        try:
            self._scene = core.Scene(vertices, triangles, threads=threads)
        except BaseException as error:  # noqa: BLE001 - handed to the thread that takes the scene
            self._error = error

    @property
    def taken(self) -> bool:
        return self._taken

    def take(self) -> core.Scene:
        """The scene, once built (the caller owns it from now on)."""
        if self._taken:
            raise RuntimeError("the scene was taken already")
        self._thread.join()
        self._taken = True
        error, self._error = self._error, None
        if error is not None:
            raise error
        scene, self._scene = self._scene, None
        return scene

    def close(self) -> None:
        """Wait for the build (it cannot be stopped midway) and free its scene if it was not taken."""
        self._thread.join()
        self._taken = True
        self._error = None
        if self._scene is not None:
            self._scene.close()
            self._scene = None
