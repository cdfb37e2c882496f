"""The vehicle and its surroundings: parameters, the mixer, the equations of motion,
actuators, wind and turbulence. Pure functions of state, input and parameters.
"""
