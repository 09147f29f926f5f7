"""The run log: fixed-size tick records, the shared-memory ring, the logger process,
MCAP writing and bulk reading (DESIGN.md §6–7)."""
