"""The package list for setuptools; everything else is in pyproject.toml.

Every package under ``fmu_src/`` plus ``torsionchain.validation`` (the checkout's ``validation/``
folder, mapped by ``package-dir`` in pyproject.toml): ``packages.find`` in pyproject.toml
cannot add a package from a second folder.
"""
from setuptools import find_packages, setup

setup(packages=find_packages("fmu_src") + ["torsionchain.validation"])
