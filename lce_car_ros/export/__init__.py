"""The car as an FMU (issue 22): an FMI 2.0 Co-Simulation unit, native and from C sources.

No ROS. :mod:`.variables` declares the FMU's variables from the parameter schema,
:mod:`.description` writes ``modelDescription.xml``, ``sources/buildDescription.xml`` and the
variables' C header, :mod:`.build` compiles ``c/`` with the system's C compiler and writes the
``.fmu`` archive. ``lce-car fmu`` is the command (docs/fmu.md).
"""
