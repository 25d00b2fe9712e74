"""pyproject.toml as pip and setuptools read it: no deprecated fields, the extras it names."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_setuptools_reads_the_project_without_a_deprecation_warning():
    """``make setup`` warned that ``project.license`` as a table is deprecated."""
    pytest.importorskip("setuptools")
    from setuptools.config.pyprojecttoml import apply_configuration
    from setuptools.dist import Distribution

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        dist = apply_configuration(Distribution(), PYPROJECT)
    assert dist.metadata.license_expression == "MIT"
    assert dist.get_name() == "vsvio"
