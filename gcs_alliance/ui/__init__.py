"""The operator's seat in a browser (issue 12): an ASGI app (Starlette) served by uvicorn in the
ground station's own event loop, a live map of the fleet with its controls, and the replay of a
run directory, or of a fleet flying no mission (``status --ui``). A thin adapter (CONTRIBUTING.md
rule 19): it reads :class:`Operator.view` (or ``FleetWatch.view``, ``orchestrator/watch.py``)
and the events, and posts the typed commands of ``orchestrator/operator.py``. docs/ui.md."""
