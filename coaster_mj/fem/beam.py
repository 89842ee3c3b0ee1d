"""Parameters of the main chassis beam FE model (thesis §3.2, App. L).

The geometry, its validation and its mass properties live in
:mod:`coaster_mj.vehicle.beam_section`: the multibody beam body (vehicle stage) and the beam FE
(this stage) read the same ``[beam_section]`` and so cannot describe two different beams.
"""

from coaster_mj.vehicle.beam_section import (  # noqa: F401  (re-exported for the FE modules)
    FACES,
    PILOT_DOFS,
    BeamParams,
    Joint,
    NonStructuralMass,
    load_beam_params,
    section_box,
    validate,
)
