"""Silhouette Bake: noise-free AO and irradiance baking for Blender.

The package imports without bpy (addon.core, the pure-numpy layers), so the core can be used and
tested outside Blender; Blender-facing modules are imported inside register().
"""
