"""Benchmarks: ``python -m benchmarks {localizers,real,planners,speed,thesis,all,demo}``."""
