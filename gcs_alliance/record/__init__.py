"""Run directories: recording, summaries and figures."""
