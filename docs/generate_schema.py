"""Regenerate the family tables of docs/spec-schema.md from the term and constraint registry.

Run from the repository root: ``python docs/generate_schema.py``. The tests check the page is
up to date (tests/test_families.py).
"""

from symmo.problem.families import write_schema

if __name__ == "__main__":
    print("docs/spec-schema.md regenerated" if write_schema() else "docs/spec-schema.md is up to date")
