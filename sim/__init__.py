"""The simulated world and robot (pymunk), with no knowledge of the bus.

``world`` loads world files, ``sonar`` models the ring, ``simulator`` steps the physics, ``score`` and
``plot`` turn a recorded track into a report and a Figure-9-style picture.
"""
