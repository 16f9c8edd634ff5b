"""The bundled controllers by name, without importing them: the light half of the registry.

`qcar-mj --help`, its choices and the scenario file's first check need the controllers'
names and one line of text, not the controllers: importing them all costs about 1.1 s
(SciPy's optimize and linalg, numba; measured with ``python -X importtime``). Each
bundled controller is listed here once, with the module that holds its
`qcar_mj.controllers.entry.ControllerEntry` (``ENTRY``); that entry takes its name and
description from here (`described`), and `qcar_mj.controllers.registry` imports the
modules in this order to build its `BUILTIN` entries. This module imports nothing of
qcar_mj's but `qcar_mj.errors`.
"""

from __future__ import annotations

import dataclasses

from qcar_mj.errors import InputError

__all__ = [
    "CONTROLLER_NAMES",
    "FILE_SEPARATOR",
    "LISTINGS",
    "Listing",
    "described",
    "is_file_reference",
    "listing",
]


@dataclasses.dataclass(frozen=True)
class Listing:
    """A bundled controller as the command line lists it.

    Attributes
    ----------
    name
        the name scenario files and ``--controller`` use.
    module
        the module holding its class and its ``ENTRY``.
    description
        one line: what the law is.
    """

    name: str
    module: str
    description: str


#: The controllers qcar_mj ships, in the order every list shows them.
LISTINGS: tuple[Listing, ...] = (
    Listing("passive", "qcar_mj.controllers.open_loop",
            "u = 0 at every corner: the passive suspension"),
    Listing("smc", "qcar_mj.controllers.smc",
            "the paper's sliding-mode / backstepping law, eq. (5), (9), (11), per corner"),
    Listing("hinf", "qcar_mj.controllers.hinf",
            "H∞ state feedback on the linearised vehicle (for the paper's ref. [35]), "
            "delay-free design"),
    Listing("hinf-delay", "qcar_mj.controllers.hinf_delay",
            "the H∞ design on the plant with a Padé model of an input delay h_max (a "
            "dynamic law)"),
    Listing("lqr", "qcar_mj.controllers.lqr",
            "LQR state feedback on the linearised vehicle (Bryson's rule), delay-free design"),
    Listing("skyhook", "qcar_mj.controllers.skyhook",
            "active skyhook damping u = -c_sky ż_s - c_gnd ż_u per corner (Karnopp 1974)"),
)  # fmt: skip
#: The names of the bundled controllers.
CONTROLLER_NAMES: tuple[str, ...] = tuple(item.name for item in LISTINGS)
_BY_NAME = {item.name: item for item in LISTINGS}
#: Between a file and a class in a controller reference: ``path/to/file.py:ClassName``.
FILE_SEPARATOR = ":"


def listing(name: str) -> Listing:
    """The bundled controller ``name``.

    Raises
    ------
    InputError
        a name that is not bundled (the message lists the bundled ones).
    """
    found = _BY_NAME.get(name)
    if found is None:
        raise InputError(f"unknown controller '{name}' (allowed: {', '.join(CONTROLLER_NAMES)})")
    return found


def described(name: str) -> str:
    """The one-line description of the bundled controller ``name`` (its ``ENTRY``'s)."""
    return listing(name).description


def is_file_reference(name: str) -> bool:
    """``name`` is ``FILE.py:ClassName`` (a class of the user's own) rather than a name."""
    path, sep, cls = name.rpartition(FILE_SEPARATOR)
    return bool(sep) and path.endswith(".py") and bool(cls)
