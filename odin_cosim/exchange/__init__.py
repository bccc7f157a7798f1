"""What odin-cosim gives to other tools: FMUs and SSP files built from its own model and controller.

``export`` (the plant FMU with reference results for an importer), ``controller_export``
(our NMPC-APF controller as a native C FMU, designed in ``_controller_design`` from
``control/``), ``controller_bench`` (that FMU against the Python controller) and ``ssp``
(the closed loop as SSP and OSP files).  It sits above ``control/`` and ``cosim/``, whose
work it packs; what reads and drives an FMU is ``odin_cosim.fmu``, below ``control/``.
"""

__all__: list[str] = []
