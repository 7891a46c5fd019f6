"""The bus: the only package that knows Zenoh.

Importing ``subsume.bus`` itself is cheap and Zenoh-free (keys, messages, clock); the Zenoh-facing
parts — ``session``, ``config.build``, ``runner``, ``mediator``, ``router`` — import zenoh when used.
"""
