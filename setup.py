"""The package list: every Python package under etcgen/ (found, never listed by hand) plus the
two data packages that live at the top level, templates/ and firmware/ (see pyproject.toml)."""

from setuptools import find_packages, setup

setup(
    packages=[*find_packages(include=["etcgen", "etcgen.*"]), "etcgen.templates", "etcgen.firmware"]
)
