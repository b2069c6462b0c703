"""The MAVLink mission protocol, client side: the pure transaction machine
(:mod:`.transaction`) and its driver over a :class:`~gcs_alliance.link.Network`
(:mod:`.protocol`: upload, download, clear, parameters, fallback preparation)."""
