"""Flown missions to real vehicles: Crazyswarm2 CSV, crazyflies.yaml, checks and a fly-back.

- :mod:`~mjswarm.export.firmware`: the numbers an export is held to (31 pieces, 4096 bytes, ...);
- :mod:`~mjswarm.export.reference`: the reference each drone flew (its commits, as they took over);
- :mod:`~mjswarm.export.refit`: least-squares refit into at most 31 C³ degree-7 pieces;
- :mod:`~mjswarm.export.poly`: Bernstein → power basis in local time, float32 Horner (pptraj.c);
- :mod:`~mjswarm.export.checks`: the firmware's and the vehicle's limits, one refusal per line;
- :mod:`~mjswarm.export.crazyswarm`: the files written (CSV, crazyflies.yaml, upload script);
- :mod:`~mjswarm.export.cflib_bytes`: the pieces as cflib packs them (the ``crazyflie`` extra);
- :mod:`~mjswarm.export.flyback`: the export flown back in MuJoCo, tracked without replanning;
- :mod:`~mjswarm.export.pipeline`: the steps in order, for the command and tests;
- :mod:`~mjswarm.cli.export`: ``python -m mjswarm.export`` (nothing here imports it).
"""
