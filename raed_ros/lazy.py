"""
Package attributes imported on first use (PEP 562), so a package import is cheap.

``from raed_ros.cell import CellConfig`` must not load pymunk, nor
``from raed_ros.models import TrainingConfig`` torch: a launcher reads its run
config long before (or without) running a simulation or a network. A package
lists where each public name is defined; :func:`exports` returns the module
``__getattr__`` / ``__dir__`` pair that imports the defining module when the
name is first read.
"""

import importlib


def exports(namespace, table):
    """
    Return ``(__getattr__, __dir__)`` for the package whose globals are ``namespace``.

    ``table`` maps each public name to the module that defines it.
    """
    package = namespace['__name__']

    def __getattr__(name):
        try:
            module = table[name]
        except KeyError:
            raise AttributeError(f'module {package!r} has no attribute {name!r}') from None
        value = getattr(importlib.import_module(module), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(table))

    return __getattr__, __dir__
