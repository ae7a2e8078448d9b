"""YAML reading shared by the object-set and scenario loaders.

PyYAML follows YAML 1.1, where ``1e-3`` (an exponent without a dot) is a string, not a
number; Drake's YAML reader, YAML 1.2 and most users read it as 0.001. :func:`safe_load` reads
such literals as floats, so an object's ``scale: 1e-3`` means what it says (the scenario's
Drake-typed fields already did), and refuses a key given twice (``{name: a, name: b}``).
"""

import re

import yaml


class _Loader(yaml.SafeLoader):
    """SafeLoader with YAML 1.2's float literals (``1e-3``, ``5E+1``, ``.5e2``) that refuses a
    key given twice in one mapping (PyYAML keeps the last silently; YAML forbids it)."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            try:
                hash(key)
            except TypeError:  # an unhashable key: PyYAML's own message below names it
                continue
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"key {key!r} appears twice in one mapping", key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$"),
    list("-+0123456789."))


def safe_load(text):
    """``yaml.safe_load`` with YAML 1.2's float literals (module notes)."""
    return yaml.load(text, Loader=_Loader)
