"""f2f's root package: the error kernel every layer shares, and nothing else.

The layers are the top-level packages ``sim``, ``faults``, ``datagen``, ``learn`` and
``bench``; each keeps its own errors beside its code (``sim/errors.py``,
``faults/errors.py``, ``datagen/errors.py``, ``learn/errors.py``), all derived from
:class:`f2f.errors.F2FError`, which the ``f2f`` command line catches. This package imports
none of the layers, so any of them can import it.
"""
