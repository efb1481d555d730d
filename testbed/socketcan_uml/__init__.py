"""A real SocketCAN ``vcan0`` on hosts whose kernel has no CAN support.

The host's kernel is used when it can provide a ``vcan`` interface
(:func:`available_vcan`); otherwise commands run inside a User-Mode Linux
guest whose kernel has the CAN modules and whose root file system is the
host's own (:func:`run_in_uml`).  ``fetch.sh`` prepares the guest kernel,
``run.sh`` boots it around one command.
"""

from testbed.socketcan_uml.runner import (
    UMLError,
    available_vcan,
    fetch,
    in_uml_guest,
    run_in_uml,
    script_path,
)

__all__ = [
    "UMLError",
    "available_vcan",
    "fetch",
    "in_uml_guest",
    "run_in_uml",
    "script_path",
]
