"""Table Tennis Sim: the Blender extension's entry point. The add-on itself lives in addon/.

Importing this file needs no bpy (pytest may import it while collecting tests/); Blender calls
register() and unregister().
"""


def register() -> None:
    from .addon import register as register_addon

    register_addon()


def unregister() -> None:
    from .addon import unregister as unregister_addon

    unregister_addon()
