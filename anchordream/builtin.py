"""The core's own components, registered through the same hooks a third-party plugin uses."""

from .executors import ProcessExecutor, SerialExecutor
from .hookspecs import hookimpl


@hookimpl
def anchordream_register_executors(register):
    register("serial", SerialExecutor, description="one job after the other, in this process")
    register("process", ProcessExecutor, description="a pool of worker processes")


@hookimpl
def anchordream_register_operators(register):
    from .expand import feasibility, ik, perturb_keystates, recombine, retime, segment, stitch

    register("segment", segment.SegmentOperator,
             description="subtasks from gripper events or given key states; free vs object-centric")
    register("perturb_keystates", perturb_keystates.PerturbKeystates,
             description="move each subtask's object on the table; its segments follow rigidly")
    register("recombine", recombine.Recombine,
             description="object segments from different seed demos, random or nearest object pose")
    register("stitch", stitch.Stitch,
             description="free-space transitions continuous in velocity and acceleration, within bounds")
    register("ik", ik.IK, description="joint trajectory for the planned TCP path, warm-started")
    register("retime", retime.Retime,
             description="time-optimal new timing (toppra) for segments past the joint limits")
    register("feasibility", feasibility.Feasibility,
             description="reject on limits, collisions, IK error, discontinuity, with the reason")


@hookimpl
def anchordream_register_demos(register):
    register("piper", "anchordream.demo:prepare",
             description="scripted PiPER pick-and-place seeds, a tiny random model: the plumbing, noise pictures")
