"""bbweights: bounded biharmonic and related deformation weights."""
__version__ = "0.1.0"
