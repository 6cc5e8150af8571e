"""The plain-text forms a scenario names, checked without opening anything: link URLs
(:mod:`bridge.forms.urls`), MAVLink 2 signing-key files (:mod:`bridge.forms.key_file`) and the
autopilots' firmware names and SITL binaries (:mod:`bridge.forms.autopilot`).

Standard library only, below both the config (which refuses a bad value before anything starts)
and the sitl engine (which opens what they name): neither a model nor MAVLink plumbing.
"""
