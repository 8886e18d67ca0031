"""anchordream-ray: run the pipeline's jobs on Ray, on this machine or a cluster.

This module only registers the name and the light parameter model; ray is imported when
the executor is first built.
"""

from anchordream import hookimpl

from .params import RayParams


@hookimpl
def anchordream_register_executors(register):
    register("ray", "anchordream_ray.executor:RayExecutor", params=RayParams, requires={"ray": "'ray>=2.60'"},
             description="Ray tasks (expand, render) and model-holding actors (generate); one machine or a cluster")
