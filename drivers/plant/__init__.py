"""The simulated rig's physics and I/O: the integrated plants (crank mechanism, linear
slider), friction, the DAC and the encoders. :mod:`drivers.loopback` puts them together
behind the Driver contract."""

from drivers.plant.crank import CrankPlant
from drivers.plant.friction import Friction
from drivers.plant.linear import LinearPlant
from drivers.plant.sensors import CrankEncoder, Dac, GaussianNoise, StripEncoder

__all__ = ["CrankEncoder", "CrankPlant", "Dac", "Friction", "GaussianNoise", "LinearPlant",
           "StripEncoder"]
