"""Register and unregister everything, symmetrically."""

import bpy

from . import io_operators, panel, preferences, prepare_ops, props, rig_ops, runtime, session_ops, takes_ops

MODULES = (props, preferences, io_operators, rig_ops, session_ops, takes_ops, panel, prepare_ops)


def _classes():
    return [cls for module in MODULES for cls in module.CLASSES]


def is_registered():
    """Whether register() has run (and unregister() not since)."""
    return bool(getattr(_classes()[0], "is_registered", False))


def register():
    """Register classes, properties, menus, the load handler and the undo handlers."""
    for cls in _classes():
        bpy.utils.register_class(cls)
    props.register_properties()
    for menu, draw in io_operators.MENUS + rig_ops.MENUS:
        menu.append(draw)
    runtime.register_handlers()
    takes_ops.register_handlers()


def unregister():
    """Undo register() in reverse: the session stops and its callbacks go first."""
    takes_ops.unregister_handlers()
    runtime.unregister_handlers()
    for menu, draw in reversed(io_operators.MENUS + rig_ops.MENUS):
        menu.remove(draw)
    props.unregister_properties()
    for cls in reversed(_classes()):
        bpy.utils.unregister_class(cls)
