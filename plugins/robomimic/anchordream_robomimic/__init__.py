"""robomimic / RoboCasa HDF5 demos (``data/demo_N/obs/...``, ``actions``) as seed demos."""

from anchordream import hookimpl

from .params import ReaderParams


@hookimpl
def anchordream_register_dataset_readers(register):
    register("robomimic", "anchordream_robomimic.reader:RobomimicReader", params=ReaderParams,
             requires={"h5py": "h5py"}, description="robomimic / RoboCasa HDF5 file (h5py)")
