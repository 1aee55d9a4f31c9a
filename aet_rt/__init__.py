"""aet-rt: the onboard runtime of the Aerial Elephant Trunk (quadrotor + three-section continuum arm)."""

__version__ = "0.1.0"
