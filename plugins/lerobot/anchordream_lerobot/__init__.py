"""LeRobot v3 datasets as seed demos and as the synthetic output, through lerobot itself."""

from anchordream import hookimpl

from .features import ReaderParams, WriterParams

REQUIRES = {"lerobot": "lerobot[dataset]"}


@hookimpl
def anchordream_register_dataset_readers(register):
    register("lerobot", "anchordream_lerobot.reader:LeRobotReader", params=ReaderParams,
             requires=REQUIRES, description="local LeRobot v3 dataset (LeRobotDataset)")


@hookimpl
def anchordream_register_dataset_writers(register):
    register("lerobot", "anchordream_lerobot.writer:LeRobotWriter", params=WriterParams,
             requires=REQUIRES, description="LeRobot v3 dataset: videos, observation.state, action, task")
