"""The physical Pioneer over P2OS: codec, SIP parsing, link, emulator and the P2OS env.

- :mod:`~facl_nav.p2os.protocol`: command numbers and packet types.
- :mod:`~facl_nav.p2os.codec`: checksum, packet and command encoding, incremental decoder.
- :mod:`~facl_nav.p2os.sip`: the standard SIP, CONFIG and SYNC2 packets, odometry, sonars.
- :mod:`~facl_nav.p2os.params`: conversion factors by robot subclass.
- :mod:`~facl_nav.p2os.link`: :class:`~facl_nav.p2os.link.P2OSLink`, the connection.
- :mod:`~facl_nav.p2os.emulator`: a P2OS robot backed by the pymunk world.
- :mod:`~facl_nav.p2os.env`: the ``facl_nav/P2OS-v0`` Gymnasium env.

See ``docs/p2os.md`` for connecting a real P2-DX and for what happens when things fail.
"""
