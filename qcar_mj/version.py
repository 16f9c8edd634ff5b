"""The package's version, in a module of its own so that any module can read it without
importing the package's public face (`qcar_mj/__init__.py`)."""

__all__ = ["__version__"]

__version__ = "0.1.0"
