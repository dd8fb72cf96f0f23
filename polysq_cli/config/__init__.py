"""Case files: schema, loading with one-line error messages, derived quantities, hashing."""

from polysq_cli.config.load import CaseError, config_hash, load_case, parse_case
from polysq_cli.config.schema import Case

__all__ = ["Case", "CaseError", "config_hash", "load_case", "parse_case"]
