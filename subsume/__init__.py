"""subsume: Brooks & Connell's subsumption architecture, one OS process per module on Eclipse Zenoh.

The layout is the architecture:

- ``subsume.bus``      the only package that knows Zenoh: keys, codec, sessions, runner, mediator;
- ``subsume.nodes``    one small file per behaviour module, and the control systems as wiring files;
- ``subsume.hardware`` the hardware-adapter process and its motor-base backends;
- ``subsume.sim``      the pymunk world and robot, with no knowledge of the bus.
"""

__version__ = "0.1.0"
