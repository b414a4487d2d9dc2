"""Silhouette Bake: noise-free AO and irradiance baking for Blender.

The package imports without bpy (``addon.core``, the pure-numpy layers), so the core can be used
and tested outside Blender; the Blender-facing modules (``blender/``) are imported inside
register().  Layout:

- pure (no bpy): ``core`` (the native library's binding), ``outputs`` (the output registry:
  every output's names, values, encodings, derivation, space conversion and preview, stated
  once), ``shade_points``, ``texels``, ``vertex_samples`` (where to integrate and how results go
  back), ``environment_maps`` (world images in the core's convention), ``settings``
  (BakeSettings), ``planning`` (quality presets, the plan), ``results`` (post-processing, the
  records a bake writes), ``output_files`` (file names, EXR and PNG files staged together),
  ``exr`` (OpenEXR files), ``staging`` (output sets that appear whole or not at all),
  ``previews`` (8-bit PNG previews);
- bpy: ``blender.export``, ``blender.world``, ``blender.selection``, ``blender.texture_sets``,
  ``blender.source_mapping``, ``blender.bake`` (the engine: ``bake()``), ``blender.images``
  (images and attributes), ``blender.props``, ``blender.operators``, ``blender.panel``;
- the command line: ``batch`` (``python3 -m addon.batch`` / ``blender -b --python addon/batch.py``).
"""


def register():
    from . import blender

    blender.register()


def unregister():
    from . import blender

    blender.unregister()
