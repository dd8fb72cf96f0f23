"""The examples in the docstrings of the public API run and print what they say.

The API is ``polysq_cli.api``: its own functions and the ``Shape`` class it re-exports (defined
in ``polysq_cli.shapes.shape``). Every public function and every public method or property of a
public class must carry at least one example.
"""

import doctest
import inspect

import pytest

import polysq_cli.api
import polysq_cli.shapes.shape


@pytest.mark.parametrize("module", [polysq_cli.api, polysq_cli.shapes.shape],
                         ids=lambda m: m.__name__)
def test_api_docstring_examples(module):
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 4
    assert result.failed == 0


def _public_members():
    """(qualified name, object) of every public function, method and property of the API."""
    for name in polysq_cli.api.__all__:
        obj = getattr(polysq_cli.api, name)
        if inspect.isfunction(obj):
            yield name, obj
        elif inspect.isclass(obj) and not issubclass(obj, Exception):
            for attr, member in vars(obj).items():
                if attr.startswith("_"):
                    continue
                if isinstance(member, (classmethod, staticmethod)):
                    member = member.__func__
                if isinstance(member, property):
                    member = member.fget
                if inspect.isfunction(member):
                    yield f"{name}.{attr}", member


def test_every_public_function_has_an_example():
    members = dict(_public_members())
    assert {"mass_properties", "contact", "contact_plane", "Shape.preset",
            "Shape.with_d_eq"} <= set(members)
    missing = [name for name, f in members.items() if ">>>" not in (f.__doc__ or "")]
    assert not missing, f"public API without a docstring example: {missing}"
