"""The bpy layer of Silhouette Bake: properties, export, world, engine, operators and panels.

Data flows one way: ``export`` / ``world`` / ``selection`` / ``texture_sets`` (Blender -> numpy)
-> ``bake`` (plan, shade points, core) -> ``images`` (write-back) <- ``operators`` / ``panel`` (UI).
The submodules are imported by ``register()``
(and by whoever uses them), not here, so importing this package costs nothing.
"""
from __future__ import annotations


def _classes():
    from . import operators, panel, props

    # Property groups first (the operators and panels refer to them), panels last.
    return props.classes + operators.classes + panel.classes


def _preview_handlers():
    import bpy

    from . import preview

    return ((bpy.app.handlers.load_pre, preview.end_before_loading),
            (bpy.app.handlers.save_pre, preview.end_before_saving))


def register() -> None:
    from . import props

    props.add_output_switches()  # the outputs' switches as the registry has them now
    for cls in _classes():
        import bpy

        bpy.utils.register_class(cls)
    props.register_properties()
    for handlers, handler in _preview_handlers():  # a preview is never saved, nor kept across files
        if handler not in handlers:
            handlers.append(handler)


def unregister() -> None:
    import bpy

    from . import operators, preview, props

    operators.cancel_running_bakes()
    for handlers, handler in _preview_handlers():
        if handler in handlers:
            handlers.remove(handler)
    preview.remove()
    preview.forget()
    props.unregister_properties()
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
