"""Files: the model file of `jifem sense` (read, check, write; its forward side), the strain CSV
and binary strain files (npy, npz, HDF5), layout files, the plausibility checks of every input
(docs/checks.md), and JSON conversion of results (docs/model-file.md)."""

from jifem.io.model_file import MonitorModel as MonitorModel
from jifem.io.model_file import load_model as load_model
from jifem.io.model_file import model_operator as model_operator
from jifem.io.strain_csv import sense as sense
