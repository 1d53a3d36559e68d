"""The paper's experiments (its Figure 6 and section 3.3), computed from the model.

Modules, in the order of the report:

``settings``        what a run computes (speeds, seeds, jobs, the model)
``ensemble``        time-domain records over seeds, next to the closed form
``figure6``         time histories of the healthy bogie at 140 km/h
``speed_sweep``     Figure 7: RMS versus speed, critical point, wheelbase filter
``damping_ratio``   Figure 8: all four dampers reduced together
``single_damper``   Figures 9-10 and Table 3: one damper reduced
``record_length``   why records and closed form differ, and by how much
``open_choices``    sensitivity to track_factor, J_w and L0
``tables``          CSV and Markdown tables
``plotting``        shared figure conventions (Agg backend, files only)
``report``          run everything, write PNG, CSV and ``report.md``

Every record is seeded, so a run is reproducible whatever the number of jobs.
"""

from damperwatch.experiments.report import Reproduction, check_output_folder, reproduce
from damperwatch.experiments.settings import ReproductionSettings

__all__ = ["Reproduction", "ReproductionSettings", "check_output_folder", "reproduce"]
