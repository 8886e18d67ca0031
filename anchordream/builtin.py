"""The core's own components, registered through the same hooks a third-party plugin uses."""

from .executors import ProcessExecutor, SerialExecutor
from .hookspecs import hookimpl


@hookimpl
def anchordream_register_executors(register):
    register("serial", SerialExecutor, description="one job after the other, in this process")
    register("process", ProcessExecutor, description="a pool of worker processes")
