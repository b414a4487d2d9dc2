"""Test and demo scenes built from Blender primitives, and Cycles reference bakes of them.

- ``generate``: builds the scenes (``generate()``, ``ensure_scenes()``); runs under the pip ``bpy``
  module or a real Blender.
- ``cycles_bake``: bakes AO / Diffuse-direct with Cycles into numpy arrays (``bake_cycles``).
- ``references``: the stored Cycles references in ``references/`` (``bake_references``,
  ``load_reference``).
"""
