"""The examples in the docstrings of the public API run and print what they say."""

import doctest

import polysq_cli.api


def test_api_docstring_examples():
    result = doctest.testmod(polysq_cli.api, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.attempted >= 4
    assert result.failed == 0
