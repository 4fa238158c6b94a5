"""Every extension point of intermash, and nothing else.

Each hook receives a ``register`` callback; a plugin calls it once per thing it provides. The core owns the
names: an unknown name fails with the list of known names, a duplicate name fails with both sources.
Implement a hook with ``@intermash_core.hookimpl``; pluggy passes an implementation only the arguments it
names, so arguments can be added to a spec later without breaking existing plugins.

The reference for every hook, with its exact signature, is ``docs/hooks.md`` (a test keeps them in sync).
"""

from __future__ import annotations

import pluggy

hookspec = pluggy.HookspecMarker("intermash")
hookimpl = pluggy.HookimplMarker("intermash")


@hookspec
def register_hand_dirs(register):
    """Register directories that contain hand folders (each with a ``hand.yaml`` manifest).

    Call ``register(path)`` once per directory. Every hand folder found there becomes a hand component
    (through the ``hands`` plugin), so an installed package can ship hands as data.
    """


@hookspec
def register_hands(register):
    """Register hand embodiments.

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.HandEmbodiment`.
    """


@hookspec
def register_representations(register):
    """Register grasp representations (encode/decode with a token layout).

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.Representation`.
    """


@hookspec
def register_generators(register):
    """Register generators (models that are trained on tokens and sample new ones).

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.Generator`.
    """


@hookspec
def register_evaluators(register):
    """Register grasp evaluators (simulators or geometric checks).

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.Evaluator`.
    """


@hookspec
def register_object_sets(register):
    """Register named object sets (built-in procedural objects, mesh folders).

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.ObjectSet`.
    """


@hookspec
def register_grasp_formats(register):
    """Register importers/exporters for public grasp dataset formats.

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns a
    :class:`intermash_core.interfaces.GraspFormat`.
    """


@hookspec
def register_ik_solvers(register):
    """Register IK solvers (decoded representation geometry -> root pose and joint angles of a hand).

    Call ``register(name, factory, config=ConfigDataclass, description="")``. ``factory(config)`` returns an
    :class:`intermash_core.interfaces.IKSolver`.
    """


@hookspec
def register_commands(subparsers):
    """Add subcommands to the ``intermash`` command line.

    ``subparsers`` is the :mod:`argparse` sub-parser action of the top-level parser. Add a parser with
    ``p = subparsers.add_parser("name", help=...)`` and set ``p.set_defaults(func=handler)``; ``handler(args)``
    returns an exit code (0 ok) or ``None``. Handlers raise :class:`intermash_core.errors.IntermashError` on
    failure; the CLI prints the message and sets the exit code.
    """
