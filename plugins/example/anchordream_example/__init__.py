"""An example third-party plugin: copy this folder to start your own."""

from anchordream import hookimpl

from .time_rescale import TimeRescale


@hookimpl
def anchordream_register_operators(register):
    register("time_rescale", TimeRescale,
             description="play a trajectory slower or faster, resampled at the same fps")
