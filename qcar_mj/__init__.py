"""qcar_mj: the nonlinear, delayed quarter car of the paper on MuJoCo."""

from qcar_mj.version import __version__

__all__ = ["__version__"]
