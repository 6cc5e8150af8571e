"""The plain-text forms a scenario names, checked without opening anything: link URLs
(:mod:`bridge.forms.urls`) and MAVLink 2 signing-key files (:mod:`bridge.forms.key_file`).

Standard library only, below both the config (which refuses a bad value before anything starts)
and the sitl engine (which opens what they name): neither a model nor MAVLink plumbing.
"""
