"""dualgait: estimate how a person walks, in 3-D, from one ordinary camera."""
