"""hookimpls of the ``hands`` plugin: hand folders, hand components, and ``intermash hand ...``."""

from __future__ import annotations

from intermash_core import hookimpl

from .registry import HandConfig, builtin_hands_dir, configured_hand_dirs, scan, user_hands_dir


@hookimpl
def register_hand_dirs(register):
    register(builtin_hands_dir())
    register(user_hands_dir())
    for d in configured_hand_dirs():
        register(d)


@hookimpl
def register_hands(register):
    from intermash_core.errors import DuplicateComponentError
    from intermash_core.registry import get_registry

    seen: dict = {}
    for folder, _plugin in get_registry().hand_dirs():
        for name, manifest_path, description in scan(folder):
            if name in seen:
                raise DuplicateComponentError("hand", name, str(seen[name]), str(manifest_path))
            seen[name] = manifest_path

            def factory(cfg, _p=manifest_path):
                from .embodiment import load_embodiment

                cfg = cfg or HandConfig()
                return load_embodiment(_p, device=cfg.device, dtype=cfg.dtype)

            register(name, factory, config=HandConfig, description=description or str(manifest_path.parent))


@hookimpl
def register_commands(subparsers):
    from .cli import add_commands

    add_commands(subparsers)
