"""The model's physics: parameters, road profiles, ISO 8608 roads and the car's exact step.

This is the code bundled into the FMUs, so it imports only the standard library and numpy.
"""
