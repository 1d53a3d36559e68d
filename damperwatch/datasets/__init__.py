"""Records at scale: generation, HDF5 storage and CSV files of recorded accelerations.

``spec``      :class:`DatasetSpec`, every setting of a synthetic dataset
``labels``    the label columns and the per-record random draws
``generate``  :func:`record_for` (one record from seed and index), :func:`generate`
``store``     the HDF5 schema, its single writer and :func:`open_dataset`
``csvio``     :func:`read_csv` / :func:`write_csv` / :func:`export_csv`
"""

from damperwatch.datasets.csvio import export_csv, read_csv, write_csv
from damperwatch.datasets.generate import check_feasible, generate, record_for
from damperwatch.datasets.labels import LABEL_COLUMNS, labels_for
from damperwatch.datasets.spec import DEFAULT_LEVELS, DatasetSpec, Range, State
from damperwatch.datasets.store import Dataset, open_dataset

__all__ = [
    "DEFAULT_LEVELS",
    "LABEL_COLUMNS",
    "Dataset",
    "DatasetSpec",
    "Range",
    "State",
    "check_feasible",
    "export_csv",
    "generate",
    "labels_for",
    "open_dataset",
    "read_csv",
    "record_for",
    "write_csv",
]
